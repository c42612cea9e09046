//! Ray casting: ray–primitive intersections (boxes, capsules, vertical cylinders, ellipsoids) and
//! a bounding-volume hierarchy over the static scene. Everything is `f64` so the rendered pixels
//! agree with [`crate::geometry::Camera::project`] to far below a pixel.

use nalgebra::{Matrix3, Point3, Vector3};

/// A ray with a unit direction.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: Point3<f64>,
    pub dir: Vector3<f64>,
}

/// Where a ray meets a surface.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Distance along the ray, metres.
    pub t: f64,
    /// Unit surface normal facing the ray.
    pub normal: Vector3<f64>,
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Point3<f64>,
    pub max: Point3<f64>,
}

impl Aabb {
    pub fn new(min: Point3<f64>, max: Point3<f64>) -> Self {
        Self { min, max }
    }

    pub fn empty() -> Self {
        Self { min: Point3::new(f64::MAX, f64::MAX, f64::MAX), max: Point3::new(f64::MIN, f64::MIN, f64::MIN) }
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb { min: self.min.inf(&o.min), max: self.max.sup(&o.max) }
    }

    pub fn centre(&self) -> Point3<f64> {
        nalgebra::center(&self.min, &self.max)
    }

    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] - margin && p[i] <= self.max[i] + margin)
    }

    /// Slab test: the entry and exit distances, if the ray meets the box before `t_max`.
    #[inline]
    pub fn slab(&self, ray: &Ray, inv_dir: &Vector3<f64>, t_max: f64) -> Option<(f64, f64)> {
        let mut t0 = 0.0f64;
        let mut t1 = t_max;
        for i in 0..3 {
            let a = (self.min[i] - ray.origin[i]) * inv_dir[i];
            let b = (self.max[i] - ray.origin[i]) * inv_dir[i];
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            t0 = t0.max(lo);
            t1 = t1.min(hi);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }

    /// Nearest intersection with the box's surface (from outside).
    pub fn intersect(&self, ray: &Ray, inv_dir: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        let (t0, _) = self.slab(ray, inv_dir, t_max)?;
        if t0 <= 1e-9 {
            return None;
        }
        let p = ray.origin + ray.dir * t0;
        // The face whose plane the entry point lies on.
        let mut best = (f64::MAX, Vector3::zeros());
        for i in 0..3 {
            for (plane, sign) in [(self.min[i], -1.0), (self.max[i], 1.0)] {
                let d = (p[i] - plane).abs();
                if d < best.0 {
                    let mut n = Vector3::zeros();
                    n[i] = sign;
                    best = (d, n);
                }
            }
        }
        Some(Hit { t: t0, normal: best.1 })
    }
}

/// An ellipsoid: centre, orientation and semi-axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    pub centre: Point3<f64>,
    /// Columns are the ellipsoid's local axes in the world.
    pub world_from_local: Matrix3<f64>,
    pub radii: Vector3<f64>,
    /// `S⁻¹ Rᵀ`: world offsets to the unit-sphere frame.
    pub unit_from_world: Matrix3<f64>,
}

impl Ellipsoid {
    pub fn new(centre: Point3<f64>, world_from_local: Matrix3<f64>, radii: Vector3<f64>) -> Self {
        let inv_s = Matrix3::from_diagonal(&Vector3::new(1.0 / radii.x, 1.0 / radii.y, 1.0 / radii.z));
        Self { centre, world_from_local, radii, unit_from_world: inv_s * world_from_local.transpose() }
    }

    pub fn bounds(&self) -> Aabb {
        // Half-extent along world axis i: the norm of row i of R·S.
        let rs = self.world_from_local * Matrix3::from_diagonal(&self.radii);
        let h = Vector3::new(rs.row(0).norm(), rs.row(1).norm(), rs.row(2).norm());
        Aabb::new(self.centre - h, self.centre + h)
    }

    pub fn bounding_radius(&self) -> f64 {
        self.radii.max()
    }

    /// Nearest intersection: `t` and the hit point in the unit-sphere frame.
    #[inline]
    pub fn intersect_local(&self, ray: &Ray, t_max: f64) -> Option<(f64, Vector3<f64>)> {
        let o = self.unit_from_world * (ray.origin - self.centre);
        let d = self.unit_from_world * ray.dir;
        let a = d.norm_squared();
        let b = o.dot(&d);
        let c = o.norm_squared() - 1.0;
        let disc = b * b - a * c;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        let mut t = (-b - sq) / a;
        if t <= 1e-9 {
            t = (-b + sq) / a;
            if t <= 1e-9 {
                return None;
            }
        }
        if t >= t_max {
            return None;
        }
        Some((t, o + d * t))
    }

    /// World normal at a unit-frame point.
    pub fn normal_at(&self, local_unit: &Vector3<f64>) -> Vector3<f64> {
        // Gradient of |S⁻¹Rᵀ(x−c)|²  ∝  R S⁻¹ (unit point).
        let inv_r = Vector3::new(1.0 / self.radii.x, 1.0 / self.radii.y, 1.0 / self.radii.z);
        (self.world_from_local * local_unit.component_mul(&inv_r)).normalize()
    }

    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        let scale = 1.0 + margin / self.radii.min();
        (self.unit_from_world * (p - self.centre)).norm() <= scale
    }
}

/// The static scene's shapes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Box(Aabb),
    /// A segment `a`–`b` swept by a sphere of radius `r` (branches).
    Capsule {
        a: Point3<f64>,
        b: Point3<f64>,
        r: f64,
    },
    /// A closed vertical cylinder (bowls).
    Cylinder {
        x: f64,
        y: f64,
        z0: f64,
        z1: f64,
        r: f64,
    },
    Ellipsoid(Ellipsoid),
}

impl Shape {
    pub fn bounds(&self) -> Aabb {
        match self {
            Shape::Box(b) => *b,
            Shape::Capsule { a, b, r } => {
                let rv = Vector3::repeat(*r);
                Aabb::new(a.inf(b) - rv, a.sup(b) + rv)
            }
            Shape::Cylinder { x, y, z0, z1, r } => {
                Aabb::new(Point3::new(x - r, y - r, *z0), Point3::new(x + r, y + r, *z1))
            }
            Shape::Ellipsoid(e) => e.bounds(),
        }
    }

    pub fn intersect(&self, ray: &Ray, inv_dir: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        let hit = match self {
            Shape::Box(b) => b.intersect(ray, inv_dir, t_max),
            Shape::Capsule { a, b, r } => capsule(ray, a, b, *r, t_max),
            Shape::Cylinder { x, y, z0, z1, r } => cylinder(ray, *x, *y, *z0, *z1, *r, t_max),
            Shape::Ellipsoid(e) => e.intersect_local(ray, t_max).map(|(t, u)| Hit { t, normal: e.normal_at(&u) }),
        }?;
        let normal = if hit.normal.dot(&ray.dir) > 0.0 { -hit.normal } else { hit.normal };
        Some(Hit { t: hit.t, normal })
    }

    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        match self {
            Shape::Box(b) => b.contains(p, margin),
            Shape::Capsule { a, b, r } => {
                let ab = b - a;
                let s = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                (p - (a + ab * s)).norm() <= r + margin
            }
            Shape::Cylinder { x, y, z0, z1, r } => {
                p.z >= z0 - margin && p.z <= z1 + margin && ((p.x - x).powi(2) + (p.y - y).powi(2)).sqrt() <= r + margin
            }
            Shape::Ellipsoid(e) => e.contains(p, margin),
        }
    }
}

/// Ray–capsule intersection (sphere-swept segment).
fn capsule(ray: &Ray, a: &Point3<f64>, b: &Point3<f64>, r: f64, t_max: f64) -> Option<Hit> {
    let ba = b - a;
    let oa = ray.origin - a;
    let baba = ba.dot(&ba);
    let bard = ba.dot(&ray.dir);
    let baoa = ba.dot(&oa);
    let rdoa = ray.dir.dot(&oa);
    let oaoa = oa.dot(&oa);
    let qa = baba - bard * bard;
    let qb = baba * rdoa - baoa * bard;
    let qc = baba * oaoa - baoa * baoa - r * r * baba;
    let h = qb * qb - qa * qc;
    if h >= 0.0 && qa.abs() > 1e-15 {
        let t = (-qb - h.sqrt()) / qa;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba && t > 1e-9 && t < t_max {
            let p = ray.origin + ray.dir * t;
            let axis_point = a + ba * (y / baba);
            return Some(Hit { t, normal: (p - axis_point).normalize() });
        }
    }
    // The end caps.
    let mut best: Option<Hit> = None;
    for c in [a, b] {
        let oc = ray.origin - c;
        let bq = oc.dot(&ray.dir);
        let cq = oc.dot(&oc) - r * r;
        let hq = bq * bq - cq;
        if hq > 0.0 {
            let t = -bq - hq.sqrt();
            if t > 1e-9 && t < t_max && best.is_none_or(|h| t < h.t) {
                let p = ray.origin + ray.dir * t;
                best = Some(Hit { t, normal: (p - c).normalize() });
            }
        }
    }
    best
}

/// Ray–closed vertical cylinder.
fn cylinder(ray: &Ray, x: f64, y: f64, z0: f64, z1: f64, r: f64, t_max: f64) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let (ox, oy) = (ray.origin.x - x, ray.origin.y - y);
    let (dx, dy) = (ray.dir.x, ray.dir.y);
    let a = dx * dx + dy * dy;
    if a > 1e-15 {
        let b = ox * dx + oy * dy;
        let c = ox * ox + oy * oy - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let z = ray.origin.z + t * ray.dir.z;
            if t > 1e-9 && t < t_max && z >= z0 && z <= z1 {
                let n = Vector3::new(ox + t * dx, oy + t * dy, 0.0) / r;
                best = Some(Hit { t, normal: n });
            }
        }
    }
    if ray.dir.z.abs() > 1e-15 {
        for (zc, nz) in [(z1, 1.0), (z0, -1.0)] {
            let t = (zc - ray.origin.z) / ray.dir.z;
            if t > 1e-9 && t < t_max && best.is_none_or(|h| t < h.t) {
                let (px, py) = (ox + t * dx, oy + t * dy);
                if px * px + py * py <= r * r {
                    best = Some(Hit { t, normal: Vector3::new(0.0, 0.0, nz) });
                }
            }
        }
    }
    best
}

/// A bounding-volume hierarchy over shapes (median split on the longest axis).
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<BvhNode>,
    /// Shape indices in leaf order.
    order: Vec<usize>,
}

#[derive(Debug, Clone)]
struct BvhNode {
    bounds: Aabb,
    /// Leaf: `start..start+count` into `order`; inner: `count == 0`, children at `start` and `start+1`.
    start: usize,
    count: usize,
}

impl Bvh {
    pub fn build(bounds: &[Aabb]) -> Self {
        let mut bvh = Bvh { nodes: Vec::new(), order: (0..bounds.len()).collect() };
        if bounds.is_empty() {
            return bvh;
        }
        bvh.nodes.push(BvhNode { bounds: Aabb::empty(), start: 0, count: 0 });
        bvh.split(0, 0, bounds.len(), bounds);
        bvh
    }

    fn split(&mut self, node: usize, start: usize, end: usize, bounds: &[Aabb]) {
        let b = self.order[start..end].iter().fold(Aabb::empty(), |acc, &i| acc.union(&bounds[i]));
        self.nodes[node].bounds = b;
        if end - start <= 2 {
            self.nodes[node].start = start;
            self.nodes[node].count = end - start;
            return;
        }
        let c = self.order[start..end].iter().fold(Aabb::empty(), |acc, &i| {
            let p = bounds[i].centre();
            acc.union(&Aabb::new(p, p))
        });
        let ext = c.max - c.min;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        self.order[start..end].sort_by(|&i, &j| bounds[i].centre()[axis].total_cmp(&bounds[j].centre()[axis]));
        let mid = (start + end) / 2;
        let left = self.nodes.len();
        self.nodes.push(BvhNode { bounds: Aabb::empty(), start: 0, count: 0 });
        self.nodes.push(BvhNode { bounds: Aabb::empty(), start: 0, count: 0 });
        self.nodes[node].start = left;
        self.nodes[node].count = 0;
        self.split(left, start, mid, bounds);
        self.split(left + 1, mid, end, bounds);
    }

    /// Nearest hit over all shapes: the shape index and the hit. `skip` excludes one shape.
    pub fn intersect(&self, shapes: &[Shape], ray: &Ray, t_max: f64, skip: Option<usize>) -> Option<(usize, Hit)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv_dir = Vector3::new(1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z);
        let mut best: Option<(usize, Hit)> = None;
        let mut limit = t_max;
        let mut stack = [0usize; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp]];
            if node.bounds.slab(ray, &inv_dir, limit).is_none() {
                continue;
            }
            if node.count > 0 {
                for &i in &self.order[node.start..node.start + node.count] {
                    if Some(i) == skip {
                        continue;
                    }
                    if let Some(h) = shapes[i].intersect(ray, &inv_dir, limit) {
                        limit = h.t;
                        best = Some((i, h));
                    }
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.start;
                stack[sp + 1] = node.start + 1;
                sp += 2;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_agrees_with_brute_force() {
        let mut rng = super::super::rng::Rng::new(3);
        let shapes: Vec<Shape> = (0..60)
            .map(|i| {
                let c = Point3::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), rng.range(1.0, 5.0));
                match i % 3 {
                    0 => Shape::Box(Aabb::new(c, c + Vector3::new(0.3, 0.2, 0.4))),
                    1 => Shape::Capsule { a: c, b: c + Vector3::new(0.5, 0.1, 0.2), r: 0.05 },
                    _ => Shape::Cylinder { x: c.x, y: c.y, z0: c.z, z1: c.z + 0.2, r: 0.1 },
                }
            })
            .collect();
        let bvh = Bvh::build(&shapes.iter().map(|s| s.bounds()).collect::<Vec<_>>());
        for _ in 0..2000 {
            let dir = Vector3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), 1.0).normalize();
            let ray = Ray { origin: Point3::origin(), dir };
            let inv = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
            let brute = shapes
                .iter()
                .enumerate()
                .filter_map(|(i, s)| s.intersect(&ray, &inv, f64::MAX).map(|h| (i, h.t)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let fast = bvh.intersect(&shapes, &ray, f64::MAX, None).map(|(i, h)| (i, h.t));
            assert_eq!(brute.map(|b| b.0), fast.map(|f| f.0));
        }
    }
}
