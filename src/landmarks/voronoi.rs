//! The bounded Voronoi diagram of one view's landmarks (spade's Delaunay triangulation).
//!
//! As the paper describes, the image is padded by its diagonal and virtual landmarks are placed on
//! the outer border of the padding, so every real landmark lies strictly inside the hull of all
//! sites and its Voronoi cell is closed. Cells are then clipped to the image rectangle. Any pixel of
//! the image is nearer to some real landmark (at most one diagonal away) than to any virtual one (at
//! least one diagonal away), so virtual cells never own image pixels.

use crate::{Error, Result};
use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, HasPosition, HierarchyHintGenerator, Point2, Triangulation};
use std::collections::HashMap;

/// A named landmark's pixel in one view.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark2d {
    pub name: String,
    pub x_px: f64,
    pub y_px: f64,
}

/// The cell of one real landmark, clipped to the image: a convex polygon, counter-clockwise in
/// image coordinates (x right, y down), not repeating its first vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct VoronoiCell {
    pub name: String,
    pub site_px: [f64; 2],
    pub polygon_px: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, Copy)]
struct Site {
    position: Point2<f64>,
    /// Index of the real landmark, or `None` for a virtual one.
    landmark: Option<usize>,
}

impl HasPosition for Site {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.position
    }
}

type Lookup = DelaunayTriangulation<Site, (), (), (), HierarchyHintGenerator<f64>>;

/// Virtual landmarks per side of the padded border.
const VIRTUAL_PER_SIDE: usize = 8;

/// A view's bounded Voronoi diagram with a fast nearest-landmark lookup.
pub struct BoundedVoronoi {
    landmarks: Vec<Landmark2d>,
    cells: Vec<VoronoiCell>,
    vertices_px: Vec<[f64; 2]>,
    lookup: Lookup,
    by_name: HashMap<String, usize>,
    width: u32,
    height: u32,
}

impl std::fmt::Debug for BoundedVoronoi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoundedVoronoi")
            .field("landmarks", &self.landmarks.len())
            .field("size", &(self.width, self.height))
            .finish()
    }
}

impl BoundedVoronoi {
    /// Builds the diagram. Refuses an empty set, non-finite or out-of-image positions (outside
    /// [−0.5, width] × [−0.5, height]), duplicate names and two landmarks on the same pixel (they
    /// would share one cell).
    pub fn new(landmarks: &[Landmark2d], width: u32, height: u32) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(Error::Geometry("a Voronoi diagram needs an image of positive size".into()));
        }
        if landmarks.is_empty() {
            return Err(Error::Geometry("no landmarks placed in this view".into()));
        }
        let (w, h) = (width as f64, height as f64);
        let mut by_name = HashMap::new();
        for (i, lm) in landmarks.iter().enumerate() {
            if !(lm.x_px.is_finite() && lm.y_px.is_finite()) {
                return Err(Error::Geometry(format!("landmark '{}' has a non-finite position", lm.name)));
            }
            // Pixel centres are at whole coordinates, so the image spans from −0.5 (the outer edge
            // of the first pixel; `Camera::contains`); cells are clipped to [0, w] × [0, h].
            if lm.x_px < -0.5 || lm.y_px < -0.5 || lm.x_px > w || lm.y_px > h {
                return Err(Error::Geometry(format!(
                    "landmark '{}' at ({:.1}, {:.1}) lies outside the {width}×{height} image",
                    lm.name, lm.x_px, lm.y_px
                )));
            }
            if by_name.insert(lm.name.clone(), i).is_some() {
                return Err(Error::Geometry(format!("landmark name '{}' is used twice in this view", lm.name)));
            }
        }
        let insert_err = |e: spade::InsertionError| Error::Geometry(format!("cannot triangulate the landmarks: {e:?}"));
        let mut full: DelaunayTriangulation<Site> = DelaunayTriangulation::new();
        let mut lookup = Lookup::new();
        let mut real_handles: Vec<FixedVertexHandle> = Vec::with_capacity(landmarks.len());
        for (i, lm) in landmarks.iter().enumerate() {
            let site = Site { position: Point2::new(lm.x_px, lm.y_px), landmark: Some(i) };
            let before = full.num_vertices();
            let handle = full.insert(site).map_err(insert_err)?;
            if full.num_vertices() == before {
                let other =
                    real_handles.iter().position(|h| *h == handle).map(|j| landmarks[j].name.as_str()).unwrap_or("?");
                return Err(Error::Geometry(format!("landmarks '{other}' and '{}' are on the same pixel", lm.name)));
            }
            real_handles.push(handle);
            lookup.insert(site).map_err(insert_err)?;
        }
        // Virtual landmarks on the border of the image padded by its diagonal.
        let diag = (w * w + h * h).sqrt();
        let (x0, y0, x1, y1) = (-diag, -diag, w + diag, h + diag);
        for k in 0..VIRTUAL_PER_SIDE {
            let t = k as f64 / VIRTUAL_PER_SIDE as f64;
            for (x, y) in
                [(x0 + t * (x1 - x0), y0), (x1, y0 + t * (y1 - y0)), (x1 - t * (x1 - x0), y1), (x0, y1 - t * (y1 - y0))]
            {
                full.insert(Site { position: Point2::new(x, y), landmark: None }).map_err(insert_err)?;
            }
        }
        let rect = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
        let mut cells = Vec::with_capacity(landmarks.len());
        let mut vertices_px = Vec::new();
        for (i, handle) in real_handles.iter().enumerate() {
            let v = full.vertex(*handle);
            let site = [landmarks[i].x_px, landmarks[i].y_px];
            let mut polygon: Vec<[f64; 2]> = Vec::new();
            for edge in v.out_edges() {
                let Some(face) = edge.face().as_inner() else {
                    return Err(Error::Geometry(format!("the cell of landmark '{}' is not closed", landmarks[i].name)));
                };
                let c = face.circumcenter();
                polygon.push([c.x, c.y]);
            }
            // Order counter-clockwise around the site (the cell is convex and contains it).
            polygon.sort_by(|a, b| {
                let ta = (a[1] - site[1]).atan2(a[0] - site[0]);
                let tb = (b[1] - site[1]).atan2(b[0] - site[0]);
                ta.total_cmp(&tb)
            });
            polygon.dedup_by(|a, b| (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
            let clipped = clip_convex(&polygon, &rect);
            for p in &clipped {
                if !vertices_px.iter().any(|q: &[f64; 2]| (q[0] - p[0]).abs() < 1e-6 && (q[1] - p[1]).abs() < 1e-6) {
                    vertices_px.push(*p);
                }
            }
            cells.push(VoronoiCell { name: landmarks[i].name.clone(), site_px: site, polygon_px: clipped });
        }
        Ok(Self { landmarks: landmarks.to_vec(), cells, vertices_px, lookup, by_name, width, height })
    }

    /// The landmarks in the order given.
    pub fn landmarks(&self) -> &[Landmark2d] {
        &self.landmarks
    }

    /// One cell per landmark, same order.
    pub fn cells(&self) -> &[VoronoiCell] {
        &self.cells
    }

    /// Distinct vertices of the clipped cells (Voronoi vertices and border crossings).
    pub fn vertices_px(&self) -> Vec<[f64; 2]> {
        self.vertices_px.clone()
    }

    /// Index of the landmark nearest to a pixel.
    pub fn nearest(&self, x_px: f64, y_px: f64) -> Option<usize> {
        if !(x_px.is_finite() && y_px.is_finite()) {
            return None;
        }
        self.lookup.nearest_neighbor(Point2::new(x_px, y_px)).and_then(|v| v.data().landmark)
    }

    /// Name of the landmark nearest to a pixel.
    pub fn nearest_name(&self, x_px: f64, y_px: f64) -> Option<&str> {
        self.nearest(x_px, y_px).map(|i| self.landmarks[i].name.as_str())
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.by_name.get(name).copied()
    }

    pub fn image_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// Sutherland–Hodgman clipping of a convex polygon by a convex, counter-clockwise clip polygon
/// (in image coordinates with y down, "counter-clockwise" means the order of `rect` above).
fn clip_convex(subject: &[[f64; 2]], clip: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut output = subject.to_vec();
    // Signed area decides which side is inside for this clip polygon's winding.
    let area: f64 = (0..clip.len())
        .map(|i| {
            let (a, b) = (clip[i], clip[(i + 1) % clip.len()]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    let sign = area.signum();
    for i in 0..clip.len() {
        if output.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % clip.len()]);
        let inside = |p: &[f64; 2]| sign * ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])) >= -1e-12;
        let intersect = |p: &[f64; 2], q: &[f64; 2]| {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let denom = dx * ey - dy * ex;
            let t = ((a[0] - p[0]) * ey - (a[1] - p[1]) * ex) / denom;
            [p[0] + t * dx, p[1] + t * dy]
        };
        let input = std::mem::take(&mut output);
        for j in 0..input.len() {
            let cur = input[j];
            let prev = input[(j + input.len() - 1) % input.len()];
            match (inside(&prev), inside(&cur)) {
                (true, true) => output.push(cur),
                (true, false) => output.push(intersect(&prev, &cur)),
                (false, true) => {
                    output.push(intersect(&prev, &cur));
                    output.push(cur);
                }
                (false, false) => {}
            }
        }
    }
    output
}

/// Area of a simple polygon (absolute value), square pixels.
pub fn polygon_area(polygon: &[[f64; 2]]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

/// Whether a point lies inside (or on) a convex polygon.
pub fn convex_contains(polygon: &[[f64; 2]], p: [f64; 2]) -> bool {
    let n = polygon.len();
    if n < 3 {
        return false;
    }
    let mut sign = 0.0;
    for i in 0..n {
        let (a, b) = (polygon[i], polygon[(i + 1) % n]);
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if cross.abs() < 1e-9 {
            continue;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
    }
    true
}
