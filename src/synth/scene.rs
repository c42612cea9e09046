//! The static aviary: the enclosure frame (square tubes on the 12 edges, mid-wall posts and
//! rails, a door), wire-mesh walls and ceiling, the concrete floor, nest boxes, bowls and branch
//! perches inside; neighbouring enclosures, a shed, pine trees, grass, a treeline and an overcast
//! sky outside. Also the cameras, the named landmarks, the calibration points and the perch sites
//! the birds use. World frame: origin at a floor corner, metres, z up; x across the short side,
//! y along the long side (y = 0 is the front wall with the door).

use super::config::SynthConfig;
use super::raycast::{Aabb, Bvh, Ellipsoid, Hit, Ray, Shape};
use super::rng::Rng;
use super::texture::{self, rgb, Rgb};
use crate::geometry::camera::rvec_from_rotation;
use crate::geometry::{Camera, LensModel};
use crate::project::WorldPoint;
use crate::{Error, Result};
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

/// What a static surface is made of (decides its texture).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    Bar,
    Branch,
    /// A nest box's plywood; the entrance hole is a disc of `hole_r` around `hole` on the face
    /// whose outward normal is `hole_normal`.
    NestBox {
        hole: Point3<f64>,
        hole_normal: Vector3<f64>,
        hole_r: f64,
    },
    Plywood,
    Steel,
    WhitePlate,
    Seeds,
    Water,
    Foliage,
    Siding,
    Roofing,
    CameraBody,
}

/// A shape and its material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    pub shape: Shape,
    pub material: Material,
}

/// A rectangle of wire mesh in the plane `coord` along `axis` (0 = x, 1 = y, 2 = z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshPanel {
    pub axis: usize,
    pub coord: f64,
    /// Extent along the two other axes, in increasing axis order.
    pub u: [f64; 2],
    pub v: [f64; 2],
}

/// Where birds can sit: a run of body-centre positions (branch, rail, roof).
#[derive(Debug, Clone, PartialEq)]
pub struct PerchLine {
    pub points: Vec<Point3<f64>>,
    /// Preferred heading along the line, radians (birds sit across or along it).
    pub heading: f64,
}

/// A named 3D point.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedPoint {
    pub name: String,
    pub position: Point3<f64>,
}

/// A bowl on the floor (birds forage around it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bowl {
    pub x: f64,
    pub y: f64,
    pub r: f64,
}

/// What a ray sees: colour, distance to the first opaque surface and that surface's primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaded {
    pub colour: Rgb,
    pub depth: f64,
    pub primitive: Option<usize>,
}

/// The static scene.
#[derive(Debug, Clone)]
pub struct Scene {
    pub width_m: f64,
    pub length_m: f64,
    pub height_m: f64,
    pub primitives: Vec<Primitive>,
    pub shapes: Vec<Shape>,
    pub bvh: Bvh,
    pub mesh: Vec<MeshPanel>,
    pub mesh_pitch_m: f64,
    pub mesh_wire_m: f64,
    pub cameras: Vec<Camera>,
    pub landmarks: Vec<NamedPoint>,
    pub calibration_points: Vec<NamedPoint>,
    pub perches: Vec<PerchLine>,
    pub bowls: Vec<Bowl>,
    /// Floor area birds forage on: x range and y range, metres.
    pub floor_area: [[f64; 2]; 2],
    pub texture_seed: u64,
}

/// Radius of the distant treeline cylinder around the enclosure, metres.
const ENV_RADIUS_M: f64 = 30.0;
/// Gap between neighbouring enclosures, metres.
const NEIGHBOUR_GAP_M: f64 = 1.0;
/// Unit vector towards the (diffuse, overcast) sun.
fn sun() -> Vector3<f64> {
    Vector3::new(0.4, -0.3, 0.85).normalize()
}

/// Overcast lighting of a surface with normal `n`.
pub fn light(n: &Vector3<f64>) -> f64 {
    0.62 + 0.28 * n.z + 0.22 * n.dot(&sun()).max(0.0)
}

impl Scene {
    /// Builds the scene for a configuration (deterministic for its seed).
    pub fn build(cfg: &SynthConfig) -> Result<Self> {
        let s = &cfg.scene;
        let (w, l, h, b) = (s.width_m, s.length_m, s.height_m, s.bar_m);
        if !(w > 1.0 && l > 1.0 && h > 1.0 && b > 0.0 && b < 0.2) {
            return Err(Error::Usage(format!(
                "synth: the enclosure must be at least 1 m on each side with bars thinner than 0.2 m (got {w} × {l} × {h} m, bars {b} m)"
            )));
        }
        if !(s.door_x_m[0] > b && s.door_x_m[1] < w - b && s.door_x_m[0] < s.door_x_m[1]) {
            return Err(Error::Usage("synth: the door posts must lie inside the front wall".into()));
        }
        let mut rng = Rng::stream(cfg.seed, &[0x5CE7E]);
        let mut prims = Vec::new();
        let bar = |shape: Aabb| Primitive { shape: Shape::Box(shape), material: Material::Bar };

        // Our enclosure and its two neighbours (same frame, no door).
        let offsets = [0.0, -(w + NEIGHBOUR_GAP_M), w + NEIGHBOUR_GAP_M];
        let mut mesh = Vec::new();
        for (k, x0) in offsets.iter().enumerate() {
            for bx in frame_bars(*x0, cfg, k == 0) {
                prims.push(bar(bx));
            }
            let (xa, xb) = (x0 + 0.0, x0 + w);
            mesh.push(MeshPanel { axis: 0, coord: xa, u: [0.0, l], v: [0.0, h] });
            mesh.push(MeshPanel { axis: 0, coord: xb, u: [0.0, l], v: [0.0, h] });
            mesh.push(MeshPanel { axis: 1, coord: 0.0, u: [xa, xb], v: [0.0, h] });
            mesh.push(MeshPanel { axis: 1, coord: l, u: [xa, xb], v: [0.0, h] });
            mesh.push(MeshPanel { axis: 2, coord: h, u: [xa, xb], v: [0.0, l] });
        }

        // Nest boxes on the two long walls, high up.
        let mut perches = Vec::new();
        let nest_specs = [(0.0, 0.26 * l + rng.range(-0.1, 0.1), 1.72), (w, 0.72 * l + rng.range(-0.1, 0.1), 1.85)];
        for (wall_x, y, z) in nest_specs {
            let inward = if wall_x == 0.0 { 1.0 } else { -1.0 };
            let (depth, width, height) = (0.15, 0.16, 0.24);
            let x_in = wall_x + inward * (b / 2.0 + depth);
            let x_wall = wall_x + inward * (b / 2.0 + 0.005);
            let (xa, xb) = if inward > 0.0 { (x_wall, x_in) } else { (x_in, x_wall) };
            let body = Aabb::new(Point3::new(xa, y - width / 2.0, z), Point3::new(xb, y + width / 2.0, z + height));
            let hole = Point3::new(x_in, y, z + 0.65 * height);
            prims.push(Primitive {
                shape: Shape::Box(body),
                material: Material::NestBox { hole, hole_normal: Vector3::new(inward, 0.0, 0.0), hole_r: 0.019 },
            });
            let roof = Aabb::new(
                Point3::new(xa.min(xb) - 0.02, y - width / 2.0 - 0.02, z + height),
                Point3::new(xa.max(xb) + 0.03, y + width / 2.0 + 0.02, z + height + 0.018),
            );
            prims.push(Primitive { shape: Shape::Box(roof), material: Material::Plywood });
            let top = z + height + 0.018 + 0.05;
            let xc = (xa + xb) / 2.0 + inward * 0.02;
            perches.push(PerchLine {
                points: vec![Point3::new(xc, y - 0.05, top), Point3::new(xc, y + 0.06, top)],
                heading: std::f64::consts::FRAC_PI_2,
            });
        }

        // Bowls on the floor.
        let mut bowls = Vec::new();
        let bowl_kinds = [
            (0.09, 0.05, Material::Seeds),
            (0.1, 0.012, Material::WhitePlate),
            (0.08, 0.04, Material::Water),
            (0.07, 0.045, Material::Seeds),
        ];
        for (r, height, top) in bowl_kinds {
            let mut pos = (0.0, 0.0);
            for _ in 0..100 {
                pos = (rng.range(0.5, w - 0.5), rng.range(0.9, l - 0.9));
                if bowls.iter().all(|o: &Bowl| ((o.x - pos.0).powi(2) + (o.y - pos.1).powi(2)).sqrt() > o.r + r + 0.15)
                {
                    break;
                }
            }
            let side = if top == Material::WhitePlate { Material::WhitePlate } else { Material::Steel };
            prims.push(Primitive {
                shape: Shape::Cylinder { x: pos.0, y: pos.1, z0: 0.0, z1: height, r },
                material: side,
            });
            if top != Material::WhitePlate {
                // The contents: a slightly smaller disc just below the rim.
                prims.push(Primitive {
                    shape: Shape::Cylinder { x: pos.0, y: pos.1, z0: 0.0, z1: height + 0.001, r: r - 0.008 },
                    material: top,
                });
            }
            bowls.push(Bowl { x: pos.0, y: pos.1, r });
        }

        // Branch perches: dead branches leaning from the floor to a wall, with side twigs.
        for i in 0..cfg.scene.branches {
            let from_left = i % 2 == 0;
            let y0 = (i as f64 + 0.5) / cfg.scene.branches.max(1) as f64 * l + rng.range(-0.3, 0.3);
            let y1 = (y0 + rng.range(-1.2, 1.2)).clamp(0.4, l - 0.4);
            let (x0, x1) = if from_left { (0.25, w - 0.12) } else { (w - 0.25, 0.12) };
            let z1 = rng.range(1.2, 1.75);
            let start = Point3::new(x0 + rng.range(-0.1, 0.1), y0.clamp(0.4, l - 0.4), 0.02);
            let end = Point3::new(x1, y1, z1);
            let n_seg = 4;
            let mut pts = vec![start];
            for k in 1..n_seg {
                let t = k as f64 / n_seg as f64;
                let mut p = start + (end - start) * t;
                p.x += rng.range(-0.12, 0.12);
                p.y += rng.range(-0.12, 0.12);
                p.z += rng.range(-0.08, 0.08);
                pts.push(p);
            }
            pts.push(end);
            for k in 0..n_seg {
                let r = 0.024 - 0.012 * k as f64 / n_seg as f64;
                let (a, bq) = (pts[k], pts[k + 1]);
                prims.push(Primitive { shape: Shape::Capsule { a, b: bq, r }, material: Material::Branch });
                // Perch slots along the upper segments (birds avoid the floor end).
                if k >= 1 {
                    let seg = bq - a;
                    let n = (seg.norm() / 0.12).floor() as usize;
                    let heading = seg.y.atan2(seg.x) + std::f64::consts::FRAC_PI_2;
                    let points = (1..n.max(1))
                        .map(|j| a + seg * (j as f64 / n as f64) + Vector3::new(0.0, 0.0, r + 0.05))
                        .collect::<Vec<_>>();
                    if !points.is_empty() {
                        perches.push(PerchLine { points, heading });
                    }
                }
                // A twig.
                if k >= 1 {
                    let base = a + (bq - a) * rng.range(0.3, 0.7);
                    let dir = Vector3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(0.2, 1.0)).normalize();
                    let tip = base + dir * rng.range(0.2, 0.45);
                    let tip =
                        Point3::new(tip.x.clamp(0.1, w - 0.1), tip.y.clamp(0.1, l - 0.1), tip.z.clamp(0.1, h - 0.3));
                    prims.push(Primitive {
                        shape: Shape::Capsule { a: base, b: tip, r: 0.006 },
                        material: Material::Branch,
                    });
                }
            }
        }

        // Perches on the mid-wall rails and the door header (birds sit just inside the mesh).
        let top_of = |z: f64| z + b / 2.0 + 0.05;
        let inset = b / 2.0 + 0.015;
        let rail_y = |x: f64, heading: f64| PerchLine {
            points: linspace(0.35, l - 0.35, 0.13).map(|y| Point3::new(x, y, top_of(s.mid_rail_m))).collect(),
            heading,
        };
        perches.push(rail_y(inset, 0.0));
        perches.push(rail_y(w - inset, 0.0));
        perches.push(PerchLine {
            points: linspace(0.35, w - 0.35, 0.13).map(|x| Point3::new(x, l - inset, top_of(s.mid_rail_m))).collect(),
            heading: std::f64::consts::FRAC_PI_2,
        });
        perches.push(PerchLine {
            points: linspace(s.door_x_m[0] + 0.08, s.door_x_m[1] - 0.08, 0.13)
                .map(|x| Point3::new(x, inset, top_of(s.door_top_m)))
                .collect(),
            heading: std::f64::consts::FRAC_PI_2,
        });

        // Outside: a shed, pine trees in the neighbouring enclosures and beyond.
        let shed = Aabb::new(Point3::new(w + 4.0, -3.5, 0.0), Point3::new(w + 7.0, -0.5, 2.3));
        prims.push(Primitive { shape: Shape::Box(shed), material: Material::Siding });
        prims.push(Primitive {
            shape: Shape::Box(Aabb::new(Point3::new(w + 3.8, -3.7, 2.3), Point3::new(w + 7.2, -0.3, 2.45))),
            material: Material::Roofing,
        });
        let trees = [
            (-(w / 2.0 + NEIGHBOUR_GAP_M), 0.3 * l, 0.55, 0.9),
            (w + NEIGHBOUR_GAP_M + 0.6 * w, 0.65 * l, 0.6, 1.0),
            (w / 2.0 + 0.5, l + 2.8, 0.9, 1.3),
            (-(w + NEIGHBOUR_GAP_M) + 0.5, l - 0.7, 0.45, 0.8),
        ];
        for (x, y, r, hz) in trees {
            // A cut pine: a main body and a ring of smaller lobes, for a ragged outline.
            let e = Ellipsoid::new(Point3::new(x, y, hz), Matrix3::identity(), Vector3::new(r, r * 0.9, hz));
            prims.push(Primitive { shape: Shape::Ellipsoid(e), material: Material::Foliage });
            for k in 0..7 {
                let a = k as f64 / 7.0 * std::f64::consts::TAU + rng.range(-0.3, 0.3);
                let z = hz * rng.range(0.5, 1.5);
                let spread = r * (1.0 - ((z - hz) / hz).powi(2)).max(0.2).sqrt() * 0.85;
                let c = Point3::new(x + spread * a.cos(), y + spread * a.sin(), z);
                let lobe = r * rng.range(0.3, 0.45);
                let e = Ellipsoid::new(c, Matrix3::identity(), Vector3::new(lobe, lobe, lobe * 1.3));
                prims.push(Primitive { shape: Shape::Ellipsoid(e), material: Material::Foliage });
            }
        }

        // Cameras, and their bodies (so each camera sees the others, as in the real footage).
        let cameras = make_cameras(cfg, &mut rng)?;
        for cam in &cameras {
            let c = cam.centre_in_world();
            let half = Vector3::new(0.03, 0.03, 0.025);
            prims.push(Primitive { shape: Shape::Box(Aabb::new(c - half, c + half)), material: Material::CameraBody });
        }

        let shapes: Vec<Shape> = prims.iter().map(|p| p.shape).collect();
        let bvh = Bvh::build(&shapes.iter().map(|s| s.bounds()).collect::<Vec<_>>());
        Ok(Scene {
            width_m: w,
            length_m: l,
            height_m: h,
            primitives: prims,
            shapes,
            bvh,
            mesh,
            mesh_pitch_m: s.mesh_pitch_m,
            mesh_wire_m: s.mesh_wire_m,
            cameras,
            landmarks: landmarks(cfg),
            calibration_points: calibration_points(cfg),
            perches,
            bowls,
            floor_area: [[0.25, w - 0.25], [0.35, l - 0.35]],
            texture_seed: rng.next_u64(),
        })
    }

    /// Nearest opaque static hit: primitive index and hit, or `None` for the ground/sky.
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<(usize, Hit)> {
        self.bvh.intersect(&self.shapes, ray, t_max, None)
    }

    /// Distance along `ray` to the first opaque surface (primitives or the ground), metres.
    pub fn depth(&self, ray: &Ray) -> (f64, Option<usize>) {
        let ground = ground_t(ray);
        match self.intersect(ray, ground) {
            Some((i, h)) => (h.t, Some(i)),
            None => (ground, None),
        }
    }

    /// The colour seen along a ray (opaque surface, then the mesh layers in front of it).
    /// `pixel_angle` is the angle one pixel subtends, radians (for texture band-limiting).
    pub fn shade(&self, ray: &Ray, pixel_angle: f64) -> Rgb {
        self.shade_and_depth(ray, pixel_angle).colour
    }

    /// The colour seen along a ray together with [`Scene::depth`]'s answer for it.
    pub fn shade_and_depth(&self, ray: &Ray, pixel_angle: f64) -> Shaded {
        let ground = ground_t(ray);
        let (t_hit, primitive, colour) = match self.intersect(ray, ground) {
            Some((i, hit)) => (hit.t, Some(i), self.shade_primitive(ray, i, &hit, pixel_angle)),
            None if ground.is_finite() => {
                let p = ray.origin + ray.dir * ground;
                let foot = ground * pixel_angle / ray.dir.z.abs().max(0.15);
                (ground, None, self.ground_colour(p.x, p.y, foot) * light(&Vector3::z()))
            }
            None => (f64::INFINITY, None, self.environment(ray, pixel_angle)),
        };
        Shaded { colour: self.composite_mesh(ray, t_hit, colour, pixel_angle), depth: t_hit, primitive }
    }

    fn ground_colour(&self, x: f64, y: f64, foot: f64) -> Rgb {
        let seed = self.texture_seed;
        let (w, l) = (self.width_m, self.length_m);
        let pad_x = [-(w + NEIGHBOUR_GAP_M) - 0.6, 2.0 * w + NEIGHBOUR_GAP_M + 0.6];
        let inside = x > 0.0 && x < w && y > 0.0 && y < l;
        let on_pad = x > pad_x[0] && x < pad_x[1] && y > -1.2 && y < l + 1.2;
        if inside {
            texture::concrete(x, y, foot, seed)
        } else if on_pad {
            // Older, dirtier concrete outside, with leaf litter.
            let c = texture::concrete(x + 50.0, y + 50.0, foot, seed ^ 0xABC) * 0.92;
            let (cover, _) = texture::spots2(x, y, 0.1, 0.12, (0.004, 0.012), foot, seed ^ 0xDEF);
            texture::mix(&c, &rgb(0.45, 0.36, 0.25), cover)
        } else {
            texture::grass(x, y, foot, seed)
        }
    }

    fn shade_primitive(&self, ray: &Ray, index: usize, hit: &Hit, pixel_angle: f64) -> Rgb {
        let p = ray.origin + ray.dir * hit.t;
        let foot = hit.t * pixel_angle / hit.normal.dot(&ray.dir).abs().max(0.2);
        let seed = self.texture_seed;
        let prim = &self.primitives[index];
        let base = match prim.material {
            Material::Bar => texture::bar(&p, foot, seed),
            Material::Branch => match prim.shape {
                Shape::Capsule { a, b, r } => {
                    let axis = (b - a).normalize();
                    let axial = (p - a).dot(&axis);
                    let radial = (p - a) - axis * axial;
                    let ref_dir = if axis.z.abs() < 0.9 { Vector3::z() } else { Vector3::x() };
                    let e1 = axis.cross(&ref_dir).normalize();
                    let e2 = axis.cross(&e1);
                    let around = radial.dot(&e2).atan2(radial.dot(&e1));
                    texture::bark(axial, around, r, foot, seed)
                }
                _ => rgb(0.5, 0.44, 0.37),
            },
            Material::NestBox { hole, hole_normal, hole_r } => {
                let on_face = hit.normal.dot(&hole_normal) > 0.9;
                if on_face && (p - hole).norm() < hole_r {
                    rgb(0.05, 0.04, 0.03)
                } else {
                    texture::plywood(p.z, p.x + p.y, foot, seed)
                }
            }
            Material::Plywood => texture::plywood(p.x + p.y, p.z, foot, seed ^ 1),
            Material::Steel => {
                rgb(0.62, 0.63, 0.65) * (1.0 + 0.2 * texture::fbm3(&p, 0.05, 3, foot, seed ^ 3) + 0.25 * hit.normal.z)
            }
            Material::WhitePlate => rgb(0.92, 0.92, 0.9),
            Material::Seeds => {
                let (cover, v) = texture::spots2(p.x, p.y, 0.006, 0.9, (0.0015, 0.003), foot, seed ^ 5);
                let husk = texture::mix(&rgb(0.75, 0.6, 0.35), &rgb(0.45, 0.3, 0.15), v);
                texture::mix(&rgb(0.55, 0.42, 0.25), &husk, cover)
            }
            Material::Water => rgb(0.45, 0.5, 0.52) * (1.0 + 0.1 * texture::fbm2(p.x, p.y, 0.05, 3, foot, seed ^ 7)),
            Material::Foliage => texture::foliage(&p, foot, seed),
            Material::Siding => texture::siding(&p, foot, seed),
            Material::Roofing => rgb(0.3, 0.3, 0.32) * (1.0 + 0.3 * texture::fbm3(&p, 0.2, 4, foot, seed ^ 9)),
            Material::CameraBody => rgb(0.06, 0.06, 0.07),
        };
        base * light(&hit.normal)
    }

    fn environment(&self, ray: &Ray, pixel_angle: f64) -> Rgb {
        let c = Point3::new(self.width_m / 2.0, self.length_m / 2.0, 0.0);
        let o = ray.origin - c;
        let (dx, dy) = (ray.dir.x, ray.dir.y);
        let a = dx * dx + dy * dy;
        if a > 1e-9 {
            let bq = o.x * dx + o.y * dy;
            let cq = o.x * o.x + o.y * o.y - ENV_RADIUS_M * ENV_RADIUS_M;
            let t = (-bq + (bq * bq - a * cq).max(0.0).sqrt()) / a;
            let p = ray.origin + ray.dir * t;
            let angle = (p.y - c.y).atan2(p.x - c.x);
            let arc = angle * ENV_RADIUS_M;
            let seed = self.texture_seed;
            let tree_h = 3.0
                + 6.0 * texture::value_noise2(arc / 9.0, 0.0, seed ^ 91)
                + 2.5 * texture::value_noise2(arc / 1.7, 1.0, seed ^ 92)
                + 1.2 * texture::value_noise2(arc / 0.35, 2.0, seed ^ 95);
            if p.z < tree_h {
                let foot = t * pixel_angle;
                let q = Point3::new(arc, p.z, 0.0);
                let bare = texture::fbm3(&q, 0.8, 6, foot, seed ^ 93);
                let c = texture::mix(&rgb(0.30, 0.33, 0.24), &rgb(0.38, 0.34, 0.30), bare * 3.0 + 0.5);
                return c * (0.8 + 0.6 * texture::fbm3(&q, 0.25, 5, foot, seed ^ 94));
            }
        }
        texture::sky(&ray.dir, self.texture_seed)
    }

    /// Blends the wire mesh panels the ray crosses before `t_hit` over `behind`.
    fn composite_mesh(&self, ray: &Ray, t_hit: f64, behind: Rgb, pixel_angle: f64) -> Rgb {
        let mut layers: [(f64, f64); 24] = [(0.0, 0.0); 24];
        let mut n = 0;
        for panel in &self.mesh {
            let d = ray.dir[panel.axis];
            if d.abs() < 1e-9 {
                continue;
            }
            let t = (panel.coord - ray.origin[panel.axis]) / d;
            if t <= 1e-6 || t >= t_hit {
                continue;
            }
            let p = ray.origin + ray.dir * t;
            let (ua, va) = match panel.axis {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            };
            let (u, v) = (p[ua], p[va]);
            if u < panel.u[0] || u > panel.u[1] || v < panel.v[0] || v > panel.v[1] {
                continue;
            }
            let foot = t * pixel_angle / d.abs().max(0.1);
            let cu = texture::wire_coverage_1d(u, self.mesh_wire_m, self.mesh_pitch_m, foot);
            let cv = texture::wire_coverage_1d(v, self.mesh_wire_m, self.mesh_pitch_m, foot);
            let cover = 1.0 - (1.0 - cu) * (1.0 - cv);
            if n < layers.len() {
                layers[n] = (t, cover);
                n += 1;
            }
        }
        let layers = &mut layers[..n];
        layers.sort_by(|a, b| b.0.total_cmp(&a.0));
        let wire = rgb(0.33, 0.33, 0.32);
        layers.iter().fold(behind, |acc, (_, cover)| texture::mix(&acc, &wire, *cover))
    }
}

/// Distance along a ray to the ground plane z = 0 (infinite when it does not go down).
pub fn ground_t(ray: &Ray) -> f64 {
    if ray.dir.z < -1e-12 && ray.origin.z > 0.0 {
        -ray.origin.z / ray.dir.z
    } else {
        f64::INFINITY
    }
}

fn linspace(a: f64, b: f64, step: f64) -> impl Iterator<Item = f64> {
    let n = ((b - a) / step).floor().max(0.0) as usize;
    (0..=n).map(move |i| a + i as f64 * step)
}

/// The frame tubes of one enclosure whose x extent starts at `x0`.
fn frame_bars(x0: f64, cfg: &SynthConfig, with_door: bool) -> Vec<Aabb> {
    let s = &cfg.scene;
    let (w, l, h, hb) = (s.width_m, s.length_m, s.height_m, s.bar_m / 2.0);
    // Posts stand on the floor; the bottom rails rest on it (centre line at half a bar).
    let post = |x: f64, y: f64, z_top: f64| {
        Aabb::new(Point3::new(x0 + x - hb, y - hb, 0.0), Point3::new(x0 + x + hb, y + hb, z_top + hb))
    };
    let along_y = |x: f64, z: f64, ya: f64, yb: f64| {
        Aabb::new(Point3::new(x0 + x - hb, ya - hb, z - hb), Point3::new(x0 + x + hb, yb + hb, z + hb))
    };
    let along_x = |y: f64, z: f64, xa: f64, xb: f64| {
        Aabb::new(Point3::new(x0 + xa - hb, y - hb, z - hb), Point3::new(x0 + xb + hb, y + hb, z + hb))
    };
    let mut bars = Vec::new();
    for (x, y) in
        [(0.0, 0.0), (w, 0.0), (0.0, l), (w, l), (0.0, l / 3.0), (0.0, 2.0 * l / 3.0), (w, l / 3.0), (w, 2.0 * l / 3.0)]
    {
        bars.push(post(x, y, h));
    }
    bars.push(post(w / 2.0, l, h));
    for z in [hb, s.mid_rail_m, h] {
        bars.push(along_y(0.0, z, 0.0, l));
        bars.push(along_y(w, z, 0.0, l));
        bars.push(along_x(0.0, z, 0.0, w));
        bars.push(along_x(l, z, 0.0, w));
    }
    // Ceiling beams.
    bars.push(along_x(l / 3.0, h, 0.0, w));
    bars.push(along_x(2.0 * l / 3.0, h, 0.0, w));
    bars.push(along_y(w / 2.0, h, 0.0, l));
    if with_door {
        for x in s.door_x_m {
            bars.push(post(x, 0.0, h));
        }
        bars.push(along_x(0.0, s.door_top_m, s.door_x_m[0], s.door_x_m[1]));
    } else {
        bars.push(post(w / 2.0, 0.0, h));
    }
    bars
}

/// The landmark names, in the paper's style, with their 3D positions (centres of the frame
/// joints; the bottom rails rest on the floor, so "bottom" joints are half a bar above it).
/// Index 1 is the front (y = 0) end of a wall, or the door post nearer the left wall.
pub fn landmarks(cfg: &SynthConfig) -> Vec<NamedPoint> {
    let s = &cfg.scene;
    let (w, l, h) = (s.width_m, s.length_m, s.height_m);
    let heights = [("bottom", s.bar_m / 2.0), ("middle", s.mid_rail_m), ("top", h)];
    let mut out = Vec::new();
    for (side, x) in [("left", 0.0), ("right", w)] {
        for (level, z) in heights {
            for (i, y) in [0.0, l / 3.0, 2.0 * l / 3.0, l].iter().enumerate() {
                out.push(NamedPoint { name: format!("{side}-{level}{}", i + 1), position: Point3::new(x, *y, z) });
            }
        }
    }
    for (level, z) in [("bottom", s.bar_m / 2.0), ("middle", s.mid_rail_m), ("top", s.door_top_m)] {
        for (i, x) in s.door_x_m.iter().enumerate() {
            out.push(NamedPoint { name: format!("door-{level}{}", i + 1), position: Point3::new(*x, 0.0, z) });
        }
    }
    for (i, (_, z)) in heights.iter().enumerate() {
        out.push(NamedPoint { name: format!("center-back{}", i + 1), position: Point3::new(w / 2.0, l, *z) });
    }
    out
}

/// Calibration points: the eight frame corners (named as
/// [`crate::project::points::enclosure_corners`] names them) and the mid-wall posts' feet and tops.
pub fn calibration_points(cfg: &SynthConfig) -> Vec<NamedPoint> {
    let s = &cfg.scene;
    let (w, l, h) = (s.width_m, s.length_m, s.height_m);
    let mut out: Vec<NamedPoint> = crate::project::points::enclosure_corners(w, l, h)
        .into_iter()
        .map(|p| NamedPoint { position: p.position(), name: p.name })
        .collect();
    for (zname, z) in [("floor", 0.0), ("ceiling", h)] {
        for (side, x) in [("left", 0.0), ("right", w)] {
            for (i, y) in [l / 3.0, 2.0 * l / 3.0].iter().enumerate() {
                out.push(NamedPoint { name: format!("{zname}-{side}-post{}", i + 1), position: Point3::new(x, *y, z) });
            }
        }
        out.push(NamedPoint { name: format!("{zname}-back-center"), position: Point3::new(w / 2.0, l, z) });
    }
    out
}

pub fn to_world_points(points: &[NamedPoint]) -> Vec<WorldPoint> {
    points
        .iter()
        .map(|p| WorldPoint { name: p.name.clone(), x_m: p.position.x, y_m: p.position.y, z_m: p.position.z })
        .collect()
}

/// Where the cameras sit (fractions of the enclosure, metres below the ceiling) and what they
/// look at: the study's layout first (one looking down across, two at the ends looking along,
/// two in corners), then three more corners/walls.
fn camera_layout(w: f64, l: f64, h: f64) -> Vec<(Point3<f64>, Point3<f64>)> {
    vec![
        (Point3::new(w - 0.15, l / 2.0, h - 0.14), Point3::new(0.3 * w, l / 2.0, 0.0)),
        (Point3::new(0.15, 0.15, h - 0.2), Point3::new(0.65 * w, 0.68 * l, 0.75)),
        (Point3::new(w / 2.0 + 0.2, l - 0.12, h - 0.12), Point3::new(w / 2.0, 0.3 * l, 0.0)),
        (Point3::new(w - 0.15, l - 0.15, h - 0.2), Point3::new(0.35 * w, 0.32 * l, 0.75)),
        (Point3::new(0.45, 0.12, h - 0.12), Point3::new(w / 2.0, 0.7 * l, 0.0)),
        (Point3::new(0.15, l / 2.0, h - 0.15), Point3::new(0.7 * w, l / 2.0, 0.0)),
        (Point3::new(w - 0.15, 0.15, h - 0.2), Point3::new(0.35 * w, 0.68 * l, 0.75)),
        (Point3::new(0.15, l - 0.15, h - 0.2), Point3::new(0.65 * w, 0.32 * l, 0.75)),
    ]
}

/// Maximum number of cameras the layout has.
pub const MAX_CAMERAS: usize = 8;

fn make_cameras(cfg: &SynthConfig, rng: &mut Rng) -> Result<Vec<Camera>> {
    if cfg.cameras == 0 || cfg.cameras > MAX_CAMERAS {
        return Err(Error::Usage(format!("synth: --cameras must be 1 to {MAX_CAMERAS}, got {}", cfg.cameras)));
    }
    if cfg.width_px < 32 || cfg.height_px < 32 {
        return Err(Error::Usage(format!(
            "synth: the image must be at least 32×32 pixels, got {}×{}",
            cfg.width_px, cfg.height_px
        )));
    }
    let s = &cfg.scene;
    let scale = cfg.width_px as f64 / 1920.0;
    let mut out = Vec::new();
    for (i, (eye, target)) in camera_layout(s.width_m, s.length_m, s.height_m).into_iter().take(cfg.cameras).enumerate()
    {
        let eye = eye + Vector3::new(rng.range(-0.03, 0.03), rng.range(-0.03, 0.03), rng.range(-0.02, 0.02));
        let target = target + Vector3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), rng.range(-0.05, 0.05));
        let forward = (target - eye).normalize();
        let right = forward.cross(&Vector3::z()).normalize();
        let down = forward.cross(&right);
        let r0 = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), rng.range(-0.03, 0.03)).into_inner();
        let r = roll * r0;
        let f = cfg.lens.focal_px * scale * (1.0 + cfg.lens.focal_spread * rng.range(-1.0, 1.0));
        let spread = cfg.lens.principal_spread_px * scale;
        let cx = (cfg.width_px as f64 - 1.0) / 2.0 + rng.range(-spread, spread);
        let cy = (cfg.height_px as f64 - 1.0) / 2.0 + rng.range(-spread, spread);
        let k = Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0);
        let mut cam = Camera::new(&format!("cam{}", i + 1), cfg.width_px, cfg.height_px, k);
        cam.model = LensModel::Fisheye;
        cam.dist = cfg.lens.fisheye_k.to_vec();
        cam.rvec = rvec_from_rotation(&r);
        cam.tvec = -(r * eye.coords);
        check_monotonic(&cam)?;
        out.push(cam);
    }
    Ok(out)
}

/// Refuses lens coefficients whose distortion folds back anywhere up to 88° off axis (the image
/// would show the same ray twice and the inverse would be ambiguous).
pub fn check_monotonic(cam: &Camera) -> Result<()> {
    let k = &cam.dist;
    let theta_d = |t: f64| {
        let t2 = t * t;
        t * (1.0 + k[0] * t2 + k[1] * t2 * t2 + k[2] * t2.powi(3) + k[3] * t2.powi(4))
    };
    let max_theta = 88f64.to_radians();
    let mut prev = 0.0;
    for i in 1..=400 {
        let t = max_theta * i as f64 / 400.0;
        let d = theta_d(t);
        if d <= prev {
            return Err(Error::Usage(format!(
                "synth: the fisheye coefficients {k:?} fold back at {:.1}° off axis; use smaller coefficients",
                t.to_degrees()
            )));
        }
        prev = d;
    }
    Ok(())
}
