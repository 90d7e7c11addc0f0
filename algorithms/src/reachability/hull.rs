//! Boundaries and hulls of output point sets: the 2-D concave hull (eq. 32's `gbd`), the
//! n-D voxel-boundary rule, and the epsilon-padded convex hull of epsilon-RandUP.

use std::collections::BTreeMap;

use geo::{Area, ConcaveHull, Contains, Coord, LineString, MultiPoint, Point, Polygon};
use rayon::prelude::*;

/// Points per parallel task of the per-point loops (below it, one task).
const PARALLEL_POINTS: usize = 8192;

/// An estimate of one output set, for queries and drawing.
#[derive(Debug, Clone)]
pub enum OutputHull {
    /// No points.
    Empty,
    /// 2-D concave hull (boundary and full modes).
    Concave(Polygon<f64>),
    /// 2-D convex hull padded by `epsilon` (RandUP). `vertices` counter-clockwise.
    PaddedConvex2 {
        vertices: Vec<[f64; 2]>,
        epsilon: f64,
    },
    /// n-D padded convex hull (RandUP, `n_y != 2`): the points themselves; membership by
    /// the distance to their convex hull (Frank-Wolfe, see [`distance_to_convex_hull`]).
    PaddedConvexN { points: Vec<Vec<f64>>, epsilon: f64 },
    /// n-D occupancy grid: the set is the union of its occupied cells.
    Voxels(VoxelGrid),
    /// A degenerate set (fewer than 4 distinct points, collinear points, or a zero extent):
    /// the points themselves.
    Points(Vec<Vec<f64>>),
}

impl OutputHull {
    /// Whether `y` lies inside the hull, or within `tol` of it.
    pub fn contains(&self, y: &[f64], tol: f64) -> bool {
        match self {
            OutputHull::Empty => false,
            OutputHull::Concave(p) => {
                let pt = Point::new(y[0], y[1]);
                p.contains(&pt) || distance_to_ring(p.exterior(), y) <= tol
            }
            OutputHull::PaddedConvex2 { vertices, epsilon } => {
                let inside = convex_contains(vertices, y);
                inside || distance_to_closed_polyline(vertices, y) <= epsilon + tol
            }
            OutputHull::PaddedConvexN { points, epsilon } => {
                distance_to_convex_hull(points, y) <= epsilon + tol
            }
            OutputHull::Voxels(g) => g.contains(y, tol),
            OutputHull::Points(pts) => pts.iter().any(|p| {
                p.iter()
                    .zip(y)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    <= tol
            }),
        }
    }

    /// The area of a 2-D hull (with the padding of a padded convex hull); `None` otherwise.
    pub fn area(&self) -> Option<f64> {
        match self {
            OutputHull::Concave(p) => Some(p.unsigned_area()),
            OutputHull::PaddedConvex2 { vertices, epsilon } => {
                let a = polygon_area(vertices);
                let perim: f64 = (0..vertices.len())
                    .map(|i| dist2(&vertices[i], &vertices[(i + 1) % vertices.len()]))
                    .sum();
                Some(a + perim * epsilon + std::f64::consts::PI * epsilon * epsilon)
            }
            _ => None,
        }
    }

    /// The closed boundary polylines to draw (2-D rings; the voxel grid's boundary cells as
    /// small squares/cubes are left to the caller).
    pub fn rings(&self) -> Vec<Vec<[f64; 2]>> {
        match self {
            OutputHull::Concave(p) => vec![p.exterior().coords().map(|c| [c.x, c.y]).collect()],
            OutputHull::PaddedConvex2 { vertices, .. } => {
                let mut r = vertices.clone();
                if let Some(f) = vertices.first() {
                    r.push(*f);
                }
                vec![r]
            }
            _ => Vec::new(),
        }
    }
}

fn dist2(a: &[f64; 2], b: &[f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn polygon_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    let mut s = 0.0;
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        s += a[0] * b[1] - a[1] * b[0];
    }
    0.5 * s.abs()
}

fn segment_distance(a: [f64; 2], b: [f64; 2], p: &[f64]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a[0] + t * dx - p[0]).powi(2) + (a[1] + t * dy - p[1]).powi(2)).sqrt()
}

fn distance_to_ring(ring: &LineString<f64>, p: &[f64]) -> f64 {
    ring.lines()
        .map(|l| segment_distance([l.start.x, l.start.y], [l.end.x, l.end.y], p))
        .fold(f64::INFINITY, f64::min)
}

fn distance_to_closed_polyline(v: &[[f64; 2]], p: &[f64]) -> f64 {
    let n = v.len();
    if n == 1 {
        return segment_distance(v[0], v[0], p);
    }
    (0..n)
        .map(|i| segment_distance(v[i], v[(i + 1) % n], p))
        .fold(f64::INFINITY, f64::min)
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Whether `p` is inside the counter-clockwise convex polygon `v` (at least 3 vertices).
fn convex_contains(v: &[[f64; 2]], p: &[f64]) -> bool {
    let n = v.len();
    if n < 3 {
        return false;
    }
    let p = [p[0], p[1]];
    (0..n).all(|i| cross(v[i], v[(i + 1) % n], p) >= 0.0)
}

/// The convex hull of 2-D points (Andrew's monotone chain), counter-clockwise, without
/// repeated or collinear vertices; returns the indices of the vertices.
pub fn convex_hull_2d(points: &[[f64; 2]]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| {
        points[a][0]
            .total_cmp(&points[b][0])
            .then(points[a][1].total_cmp(&points[b][1]))
            .then(a.cmp(&b))
    });
    idx.dedup_by(|a, b| points[*a] == points[*b]);
    if idx.len() < 3 {
        return idx;
    }
    let mut hull: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &usize>> = if pass == 0 {
            Box::new(idx.iter())
        } else {
            Box::new(idx.iter().rev())
        };
        for &i in iter {
            while hull.len() >= start + 2
                && cross(
                    points[hull[hull.len() - 2]],
                    points[hull[hull.len() - 1]],
                    points[i],
                ) <= 0.0
            {
                hull.pop();
            }
            hull.push(i);
        }
        hull.pop();
    }
    hull
}

/// The distance from `y` to the convex hull of `points` by Frank-Wolfe with exact line search
/// (at most 500 iterations, from the nearest point). Returns an upper bound of the distance
/// (the distance to the iterate, a point of the hull), so "within epsilon" answers are
/// conservative.
pub fn distance_to_convex_hull(points: &[Vec<f64>], y: &[f64]) -> f64 {
    if points.is_empty() {
        return f64::INFINITY;
    }
    let d2 = |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, z)| (x - z).powi(2)).sum() };
    let mut x: Vec<f64> = points
        .iter()
        .min_by(|a, b| d2(a, y).total_cmp(&d2(b, y)))
        .expect("non-empty")
        .clone();
    let n = y.len();
    for _ in 0..500 {
        // Gradient g = x - y; vertex s minimises g . s.
        let g: Vec<f64> = (0..n).map(|i| x[i] - y[i]).collect();
        let s = points
            .iter()
            .min_by(|a, b| {
                let ga: f64 = (0..n).map(|i| g[i] * a[i]).sum();
                let gb: f64 = (0..n).map(|i| g[i] * b[i]).sum();
                ga.total_cmp(&gb)
            })
            .expect("non-empty");
        let dir: Vec<f64> = (0..n).map(|i| s[i] - x[i]).collect();
        let gap: f64 = -(0..n).map(|i| g[i] * dir[i]).sum::<f64>();
        let dd: f64 = dir.iter().map(|v| v * v).sum();
        if gap <= 1e-14 || dd == 0.0 {
            break;
        }
        let t = (gap / dd).clamp(0.0, 1.0);
        for i in 0..n {
            x[i] += t * dir[i];
        }
    }
    d2(&x, y).sqrt()
}

/// An occupancy grid of cubic cells over a point set's bounding box (dense, row-major).
#[derive(Debug, Clone)]
pub struct VoxelGrid {
    pub origin: Vec<f64>,
    pub cell: f64,
    pub dims: Vec<usize>,
    pub occupied: Vec<bool>,
}

impl VoxelGrid {
    /// A grid of `cells` cells along the longest axis of the points' bounding box.
    pub fn new(points: &[&[f64]], cells: usize) -> Self {
        Self::with_cells(points, cells).0
    }

    /// [`VoxelGrid::new`], and the cell of each point. The cells are computed in parallel
    /// (each is a function of its point and the bounds alone, so the result does not depend
    /// on the threads).
    pub fn with_cells(points: &[&[f64]], cells: usize) -> (Self, Vec<usize>) {
        let n = points[0].len();
        // The bounds by blocks in parallel: `min` and `max` give the same bounds in any order
        // (but for the sign of a zero bound, which changes no cell).
        let bounds = |block: &[&[f64]]| {
            let mut lo = vec![f64::INFINITY; n];
            let mut hi = vec![f64::NEG_INFINITY; n];
            for p in block {
                for i in 0..n {
                    lo[i] = lo[i].min(p[i]);
                    hi[i] = hi[i].max(p[i]);
                }
            }
            (lo, hi)
        };
        let (lo, hi) = points
            .par_chunks(PARALLEL_POINTS)
            .map(bounds)
            .reduce_with(|(mut lo, mut hi), (l, h)| {
                for i in 0..n {
                    lo[i] = lo[i].min(l[i]);
                    hi[i] = hi[i].max(h[i]);
                }
                (lo, hi)
            })
            .expect("at least one point");
        let extent = (0..n).map(|i| hi[i] - lo[i]).fold(0.0, f64::max);
        // A zero extent gives a zero cell: every point is in the one cell.
        let cell = extent / cells as f64;
        let dims: Vec<usize> = (0..n)
            .map(|i| {
                if cell > 0.0 {
                    ((((hi[i] - lo[i]) / cell).floor() as usize) + 1).clamp(1, cells + 1)
                } else {
                    1
                }
            })
            .collect();
        let total = dims.iter().product();
        let mut g = Self {
            origin: lo,
            cell,
            dims,
            occupied: vec![false; total],
        };
        let of: Vec<usize> = points
            .par_iter()
            .with_min_len(PARALLEL_POINTS)
            .map(|p| g.cell_of(p))
            .collect();
        for &c in &of {
            g.occupied[c] = true;
        }
        (g, of)
    }

    /// The linear index of the cell holding `p` (clamped into the grid).
    pub fn cell_of(&self, p: &[f64]) -> usize {
        let mut lin = 0;
        for (i, &pi) in p.iter().enumerate() {
            let t = if self.cell > 0.0 {
                (pi - self.origin[i]) / self.cell
            } else {
                0.0
            };
            // `t.max(0) as usize` is `floor(t).max(0) as usize` (truncation is the floor of a
            // non-negative number; NaN goes to 0 both ways) without a call to libm's `floor`
            // (the default x86-64 target has no rounding instruction): it runs per output.
            let c = (t.max(0.0) as usize).min(self.dims[i] - 1);
            lin = lin * self.dims[i] + c;
        }
        lin
    }

    fn linear(&self, c: &[i64]) -> Option<usize> {
        let mut lin = 0;
        for (i, &v) in c.iter().enumerate() {
            if v < 0 || v >= self.dims[i] as i64 {
                return None;
            }
            lin = lin * self.dims[i] + v as usize;
        }
        Some(lin)
    }

    /// Whether the occupied cell `lin` has an empty (or out-of-grid) neighbour: face
    /// neighbours in n-D, and also the diagonal ones in 2-D (8-neighbourhood).
    pub fn is_boundary_cell(&self, lin: usize) -> bool {
        let n = self.dims.len();
        let mut scratch = vec![0; 2 * n];
        self.has_empty_neighbour(lin, &self.neighbour_offsets(), &mut scratch)
    }

    /// The offsets of a cell's neighbours (see [`VoxelGrid::is_boundary_cell`]), flat, `n`
    /// entries each.
    fn neighbour_offsets(&self) -> Vec<i64> {
        let n = self.dims.len();
        let mut o = Vec::new();
        if n == 2 {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    if dx != 0 || dy != 0 {
                        o.extend([dx, dy]);
                    }
                }
            }
        } else {
            for i in 0..n {
                for s in [-1i64, 1] {
                    o.extend((0..n).map(|k| if k == i { s } else { 0 }));
                }
            }
        }
        o
    }

    /// [`VoxelGrid::is_boundary_cell`] with the offsets given and `scratch` (`2 n` entries:
    /// the cell's coordinates, then a neighbour's).
    fn has_empty_neighbour(&self, lin: usize, offsets: &[i64], scratch: &mut [i64]) -> bool {
        let n = self.dims.len();
        let (c, nb) = scratch.split_at_mut(n);
        let mut rest = lin;
        for i in (0..n).rev() {
            c[i] = (rest % self.dims[i]) as i64;
            rest /= self.dims[i];
        }
        offsets.chunks_exact(n).any(|o| {
            for i in 0..n {
                nb[i] = c[i] + o[i];
            }
            match self.linear(nb) {
                None => true,
                Some(l) => !self.occupied[l],
            }
        })
    }

    /// The boundary flag of every cell (false for empty cells).
    pub fn boundary_cells(&self) -> Vec<bool> {
        let offsets = self.neighbour_offsets();
        let mut scratch = vec![0; 2 * self.dims.len()];
        (0..self.occupied.len())
            .map(|l| self.occupied[l] && self.has_empty_neighbour(l, &offsets, &mut scratch))
            .collect()
    }

    /// Whether `y` lies in an occupied cell, or within `tol` of one.
    pub fn contains(&self, y: &[f64], tol: f64) -> bool {
        let n = y.len();
        let widest = self.dims.iter().copied().max().unwrap_or(1) as f64;
        let r = (tol / self.cell).ceil().min(widest) as i64;
        let base: Vec<i64> = (0..n)
            .map(|i| ((y[i] - self.origin[i]) / self.cell).floor() as i64)
            .collect();
        let mut offset = vec![-r; n];
        loop {
            let c: Vec<i64> = (0..n).map(|i| base[i] + offset[i]).collect();
            if let Some(l) = self.linear(&c) {
                if self.occupied[l] {
                    let d2: f64 = (0..n)
                        .map(|i| {
                            let lo = self.origin[i] + c[i] as f64 * self.cell;
                            let hi = lo + self.cell;
                            (lo - y[i]).max(0.0).max(y[i] - hi).powi(2)
                        })
                        .sum();
                    if d2.sqrt() <= tol {
                        return true;
                    }
                }
            }
            let mut i = 0;
            loop {
                if i == n {
                    return false;
                }
                offset[i] += 1;
                if offset[i] <= r {
                    break;
                }
                offset[i] = -r;
                i += 1;
            }
        }
    }
}

/// The boundary of a point set (eq. 32): the indices of the points whose outputs lie on it,
/// ascending, and the hull for queries.
///
/// Both rules start from an occupancy grid of `grid` cells across the set: a boundary cell is
/// an occupied cell with an empty (or out-of-grid) neighbour (8-neighbourhood in 2-D, face
/// neighbours otherwise), and its representative is the point farthest from the set's centroid
/// (lowest index on ties). This bounds the boundary count by the grid's boundary cells
/// (`O(grid^(n_y - 1))`), whatever the number of points, so the cost of a step does not grow
/// with the set.
///
/// Cost (issue 27, 1e5 points a step): the grid's bounds and each point's cell are computed
/// in parallel blocks (the same values in any order); the centroid (a sum in point order), the
/// per-cell farthest point (a dense array over the cells) and the concave hull are serial.
///
/// - 2-D: the concave hull (`geo::ConcaveHull`, `concavity`) of the representatives; the
///   boundary points are its vertices.
/// - Other dimensions: the voxel-boundary rule: the representatives themselves.
/// - Up to 3 distinct representatives (or collinear ones): every representative.
pub fn boundary(points: &[&[f64]], concavity: f64, grid: usize) -> (Vec<usize>, OutputHull) {
    let n = points.len();
    if n == 0 {
        return (Vec::new(), OutputHull::Empty);
    }
    let dim = points[0].len();
    let (vox, cells) = VoxelGrid::with_cells(points, grid);
    let degenerate = || OutputHull::Points(points.iter().map(|p| p.to_vec()).collect());
    // One pass for every axis; each sum in point order from `-0.0`, as `Iterator::sum`.
    let mut centroid = vec![-0.0; dim];
    for p in points {
        for (c, v) in centroid.iter_mut().zip(p.iter()) {
            *c += v;
        }
    }
    for c in &mut centroid {
        *c /= n as f64;
    }
    let on_boundary = vox.boundary_cells();
    // Per cell, the first point and then any farther one (`NONE`: no point yet), a dense
    // array over the cells.
    const NONE: usize = usize::MAX;
    let mut best: Vec<(f64, usize)> = vec![(0.0, NONE); vox.occupied.len()];
    for (k, (p, &c)) in points.iter().zip(&cells).enumerate() {
        if !on_boundary[c] {
            continue;
        }
        let d: f64 = (0..dim).map(|i| (p[i] - centroid[i]).powi(2)).sum();
        let e = &mut best[c];
        if e.1 == NONE || d > e.0 {
            *e = (d, k);
        }
    }
    let mut reps: Vec<usize> = best
        .iter()
        .filter(|e| e.1 != NONE)
        .map(|&(_, k)| k)
        .collect();
    reps.sort_unstable();
    if dim != 2 {
        let flat = vox.cell == 0.0 || vox.dims.iter().filter(|&&d| d > 1).count() < dim;
        return (
            reps,
            if flat {
                degenerate()
            } else {
                OutputHull::Voxels(vox)
            },
        );
    }
    let flat: Vec<[f64; 2]> = reps.iter().map(|&k| [points[k][0], points[k][1]]).collect();
    let mut distinct = flat.clone();
    distinct.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    distinct.dedup();
    if distinct.len() < 4 || convex_hull_2d(&distinct).len() < 3 {
        // Too few or collinear points: no polygon; every representative is on the boundary.
        return (reps, degenerate());
    }
    let mp = MultiPoint::new(distinct.iter().map(|p| Point::new(p[0], p[1])).collect());
    let poly = mp.concave_hull(concavity);
    let mut by_coord: BTreeMap<(u64, u64), usize> = BTreeMap::new();
    for (j, &k) in reps.iter().enumerate() {
        by_coord
            .entry((flat[j][0].to_bits(), flat[j][1].to_bits()))
            .or_insert(k);
    }
    let mut idx: Vec<usize> = poly
        .exterior()
        .coords()
        .filter_map(|c: &Coord<f64>| by_coord.get(&(c.x.to_bits(), c.y.to_bits())).copied())
        .collect();
    idx.sort_unstable();
    idx.dedup();
    (idx, OutputHull::Concave(poly))
}

/// The epsilon-padded convex hull of a point set (epsilon-RandUP) and its vertices' indices.
pub fn padded_convex_hull(points: &[&[f64]], epsilon: f64) -> (Vec<usize>, OutputHull) {
    if points.is_empty() {
        return (Vec::new(), OutputHull::Empty);
    }
    if points[0].len() == 2 {
        let flat: Vec<[f64; 2]> = points.iter().map(|p| [p[0], p[1]]).collect();
        let mut idx = convex_hull_2d(&flat);
        let vertices = idx.iter().map(|&k| flat[k]).collect();
        idx.sort_unstable();
        (idx, OutputHull::PaddedConvex2 { vertices, epsilon })
    } else {
        (
            Vec::new(),
            OutputHull::PaddedConvexN {
                points: points.iter().map(|p| p.to_vec()).collect(),
                epsilon,
            },
        )
    }
}
