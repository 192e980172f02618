//! Volume of the convex hull of a point set: Quickhull (Barber, Dobkin & Huhdanpaa, "The
//! quickhull algorithm for convex hulls", ACM TOMS 22(4), 1996). Each face keeps the points
//! outside it; the farthest of them is added next, so new faces are never slivers decided
//! by rounding, and every point is added at most once (it always ends).

use glam::DVec3;

#[derive(Debug, Clone)]
struct Face {
    v: [usize; 3],
    normal: DVec3,
    offset: f64,
    /// Points outside this face not yet on the hull.
    outside: Vec<usize>,
    alive: bool,
}

impl Face {
    fn new(points: &[DVec3], v: [usize; 3]) -> Self {
        let [a, b, c] = v.map(|i| points[i]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        Self {
            v,
            normal,
            offset: normal.dot(a),
            outside: Vec::new(),
            alive: true,
        }
    }

    fn distance(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }
}

/// Volume of the convex hull of `points`, cubic metres; 0 for fewer than four points or a
/// flat (coplanar, collinear) set. Points within `1e-7` of the set's extent of a face count
/// as on it (a tenth of a micrometre for a 10 cm set: no volume worth measuring, and it
/// keeps the faces from becoming slivers whose normals rounding decides).
pub fn convex_hull_volume(points: &[DVec3]) -> f64 {
    match hull(points) {
        Some((faces, inside, points)) => faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.v.map(|i| points[i] - inside);
                a.dot(b.cross(c)) / 6.0
            })
            .sum::<f64>()
            .abs(),
        None => 0.0,
    }
}

/// The hull's faces (outward), a point inside it and the (deduplicated) points the faces index;
/// `None` for a flat set.
fn hull(points: &[DVec3]) -> Option<(Vec<Face>, DVec3, Vec<DVec3>)> {
    if points.len() < 4 {
        return None;
    }
    let (lo, hi) = points
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let extent = (hi - lo).length();
    if extent.is_nan() || extent <= 0.0 {
        return None;
    }
    let eps = 1e-7 * extent;
    // One point per cell of a grid of 1e-5 of the extent: near-coincident points (a
    // tracked tip at rest) are what makes an incremental hull build slivers whose
    // orientation rounding decides. The volume changes by at most area × grid.
    let grid = 1e-5 * extent;
    let mut cells: Vec<((i64, i64, i64), usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = (*p - lo) / grid;
            (
                (q.x.round() as i64, q.y.round() as i64, q.z.round() as i64),
                i,
            )
        })
        .collect();
    cells.sort_unstable();
    cells.dedup_by_key(|c| c.0);
    let owned: Vec<DVec3> = cells.iter().map(|&(_, i)| points[i]).collect();
    let points = &owned[..];
    if points.len() < 4 {
        return None;
    }
    // A first tetrahedron of extreme points.
    let i0 = (0..points.len())
        .min_by(|&a, &b| points[a].x.total_cmp(&points[b].x))
        .unwrap_or(0);
    let far = |f: &dyn Fn(DVec3) -> f64| {
        (0..points.len())
            .max_by(|&a, &b| f(points[a]).total_cmp(&f(points[b])))
            .unwrap_or(0)
    };
    let p0 = points[i0];
    let i1 = far(&|p| (p - p0).length());
    let axis = (points[i1] - p0).normalize_or_zero();
    let i2 = far(&|p| (p - p0).cross(axis).length());
    let n = (points[i1] - p0).cross(points[i2] - p0).normalize_or_zero();
    if (points[i2] - p0).cross(axis).length() <= eps || n == DVec3::ZERO {
        return None;
    }
    let i3 = far(&|p| n.dot(p - p0).abs());
    if n.dot(points[i3] - p0).abs() <= eps {
        return None;
    }
    let inside = (points[i0] + points[i1] + points[i2] + points[i3]) / 4.0;
    let mut faces: Vec<Face> = Vec::new();
    for v in [[i0, i1, i2], [i0, i1, i3], [i0, i2, i3], [i1, i2, i3]] {
        let mut face = Face::new(points, v);
        if face.distance(inside) > 0.0 {
            face = Face::new(points, [v[0], v[2], v[1]]);
        }
        faces.push(face);
    }
    for (i, &p) in points.iter().enumerate() {
        if let Some(f) = faces.iter_mut().find(|f| f.distance(p) > eps) {
            f.outside.push(i);
        }
    }
    let mut pending: Vec<usize> = (0..4).collect();
    let mut edges: Vec<(usize, usize)> = Vec::new();
    let mut orphans: Vec<usize> = Vec::new();
    while let Some(f) = pending.pop() {
        if !faces[f].alive || faces[f].outside.is_empty() {
            continue;
        }
        let (far_at, &apex) = faces[f]
            .outside
            .iter()
            .enumerate()
            .max_by(|a, b| {
                let (da, db) = (
                    faces[f].distance(points[*a.1]),
                    faces[f].distance(points[*b.1]),
                );
                da.total_cmp(&db)
            })
            .expect("non-empty");
        faces[f].outside.swap_remove(far_at);
        let p = points[apex];
        let visible: Vec<usize> = (0..faces.len())
            .filter(|&g| faces[g].alive && (g == f || faces[g].distance(p) > eps))
            .collect();
        edges.clear();
        orphans.clear();
        for &g in &visible {
            let [a, b, c] = faces[g].v;
            edges.extend([(a, b), (b, c), (c, a)]);
            orphans.append(&mut faces[g].outside);
            faces[g].alive = false;
        }
        // The horizon: edges of visible faces whose other face is not visible.
        let horizon: Vec<(usize, usize)> = edges
            .iter()
            .copied()
            .filter(|&(a, b)| !edges.contains(&(b, a)))
            .collect();
        let first_new = faces.len();
        for (a, b) in horizon {
            faces.push(Face::new(points, [a, b, apex]));
        }
        for &q in &orphans {
            if q == apex {
                continue;
            }
            if let Some(g) = (first_new..faces.len()).find(|&g| faces[g].distance(points[q]) > eps)
            {
                faces[g].outside.push(q);
            }
        }
        pending.extend(first_new..faces.len());
        if faces.len() > 64 * points.len() {
            // Rounding has broken the hull (never seen after the snapping); stop rather
            // than spin, with the hull so far.
            break;
        }
    }
    faces.retain(|f| f.alive);
    Some((faces, inside, owned))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tetrahedron_and_interior_points() {
        let mut pts = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        pts.push(DVec3::splat(0.1));
        assert!((convex_hull_volume(&pts) - 1.0 / 6.0).abs() < 1e-12);
        assert_eq!(
            convex_hull_volume(&[DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::ONE.with_z(0.0)]),
            0.0
        );
    }

    #[test]
    fn a_wandering_path_lies_inside_its_hull() {
        // Points in time order along a smooth path with pauses (repeated points): the case
        // that broke an earlier version.
        let mut rng = crate::sim::rng::Rng::new(8);
        let mut p = DVec3::new(0.0, 0.08, -0.14);
        let mut v = DVec3::ZERO;
        let mut points = Vec::new();
        for k in 0..5000 {
            if k % 300 < 60 {
                points.push(p);
                continue;
            }
            v = 0.95 * v + 2e-5 * DVec3::new(rng.normal(), rng.normal(), rng.normal());
            p += v;
            points.push(p);
        }
        let (faces, _, _) = hull(&points).unwrap();
        assert!(faces.len() <= 2 * points.len());
        assert!(faces.iter().all(|f| f.outside.is_empty()));
        // Within the deduplication grid (1e-5 of the extent) of the hull.
        let (lo, hi) = points
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), p| {
                (l.min(*p), h.max(*p))
            });
        let tolerance = 1e-5 * (hi - lo).length();
        for q in &points {
            for f in &faces {
                assert!(
                    f.distance(*q) <= tolerance,
                    "{} vs {tolerance}",
                    f.distance(*q)
                );
            }
        }
        let v = convex_hull_volume(&points);
        assert!(v > 0.0 && v.is_finite());
    }
}
