//! Volume of the convex hull of a point set (incremental hull, Clarkson & Shor's
//! randomised-incremental idea without the randomisation: "Applications of random sampling
//! in computational geometry, II", Discrete Comput. Geom. 4, 1989; O'Rourke,
//! "Computational Geometry in C", 2nd ed., 1998, ch. 4).

use glam::DVec3;

#[derive(Debug, Clone, Copy)]
struct Face {
    v: [usize; 3],
    normal: DVec3,
    offset: f64,
}

impl Face {
    fn new(points: &[DVec3], v: [usize; 3]) -> Self {
        let [a, b, c] = v.map(|i| points[i]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        Self {
            v,
            normal,
            offset: normal.dot(a),
        }
    }

    fn distance(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }
}

/// Volume of the convex hull of `points`, cubic metres; 0 for fewer than four points or a
/// flat (coplanar, collinear) set. Points within `1e-9` of the set's extent of a face count
/// as on it.
pub fn convex_hull_volume(points: &[DVec3]) -> f64 {
    if points.len() < 4 {
        return 0.0;
    }
    let (lo, hi) = points
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let extent = (hi - lo).length();
    if !(extent > 0.0) {
        return 0.0;
    }
    let eps = 1e-9 * extent;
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
        return 0.0;
    }
    let i3 = far(&|p| n.dot(p - p0).abs());
    if n.dot(points[i3] - p0).abs() <= eps {
        return 0.0;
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
    let mut visible: Vec<usize> = Vec::new();
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        if [i0, i1, i2, i3].contains(&i) {
            continue;
        }
        visible.clear();
        visible.extend((0..faces.len()).filter(|&f| faces[f].distance(p) > eps));
        if visible.is_empty() {
            continue;
        }
        edges.clear();
        for &f in &visible {
            let [a, b, c] = faces[f].v;
            edges.extend([(a, b), (b, c), (c, a)]);
        }
        // The horizon: edges of visible faces whose other face is not visible.
        let horizon: Vec<(usize, usize)> = edges
            .iter()
            .copied()
            .filter(|&(a, b)| !edges.contains(&(b, a)))
            .collect();
        for &f in visible.iter().rev() {
            faces.swap_remove(f);
        }
        for (a, b) in horizon {
            faces.push(Face::new(points, [a, b, i]));
        }
    }
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.v.map(|i| points[i] - inside);
            a.dot(b.cross(c)) / 6.0
        })
        .sum::<f64>()
        .abs()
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
}
