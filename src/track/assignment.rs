//! Linear assignment on real-valued costs with forbidden pairs: the global minimum-cost matching
//! (Kuhn–Munkres from the `pathfinding` crate, on costs scaled to integers) and the greedy
//! nearest-first matching of the paper's baseline. Used by the tracker, gap closing and the MOT
//! metrics.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// A rows × cols cost matrix; `None` marks a pair that may not be matched.
#[derive(Debug, Clone, PartialEq)]
pub struct CostMatrix {
    rows: usize,
    cols: usize,
    costs: Vec<Option<f64>>,
}

/// One matched pair and its cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    pub row: usize,
    pub col: usize,
    pub cost: f64,
}

impl CostMatrix {
    /// A matrix with every pair forbidden.
    pub fn forbidden(rows: usize, cols: usize) -> Self {
        Self { rows, cols, costs: vec![None; rows * cols] }
    }

    /// From a cost function; non-finite costs are treated as forbidden.
    pub fn from_fn(rows: usize, cols: usize, mut cost: impl FnMut(usize, usize) -> Option<f64>) -> Self {
        let mut m = Self::forbidden(rows, cols);
        for r in 0..rows {
            for c in 0..cols {
                m.set(r, c, cost(r, c));
            }
        }
        m
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Sets one cost (`None` or a non-finite value forbids the pair).
    pub fn set(&mut self, row: usize, col: usize, cost: Option<f64>) {
        self.costs[row * self.cols + col] = cost.filter(|c| c.is_finite());
    }

    pub fn get(&self, row: usize, col: usize) -> Option<f64> {
        self.costs[row * self.cols + col]
    }
}

/// The assignment of allowed pairs with the smallest total cost among those with the most pairs.
///
/// Forbidden pairs are replaced by a cost so large that choosing one is never better than any
/// allowed alternative (as py-motmetrics does: `2·r·c + 1` with `c` the largest |cost| + 1), the
/// full problem is solved, and forbidden pairs are dropped from the answer. Costs are scaled to
/// 64-bit integers with a resolution finer than 1e-12 of the largest cost.
pub fn min_cost_assignment(m: &CostMatrix) -> Vec<Pair> {
    if m.rows == 0 || m.cols == 0 {
        return Vec::new();
    }
    let finite: Vec<f64> = m.costs.iter().flatten().copied().collect();
    if finite.is_empty() {
        return Vec::new();
    }
    let r = m.rows.min(m.cols) as f64;
    let c = finite.iter().fold(0.0f64, |a, v| a.max(v.abs())) + 1.0;
    let large = 2.0 * r * c + 1.0;
    // Keep the total of any assignment well inside i64: r · large · scale ≤ 2^60.
    let scale = (2f64.powi(60) / (r * large)).min(1e12);
    let to_int = |v: f64| (v * scale).round() as i64;
    let transpose = m.rows > m.cols;
    let (nr, nc) = if transpose { (m.cols, m.rows) } else { (m.rows, m.cols) };
    let mut values = Vec::with_capacity(nr * nc);
    for i in 0..nr {
        for j in 0..nc {
            let (row, col) = if transpose { (j, i) } else { (i, j) };
            values.push(to_int(m.get(row, col).unwrap_or(large)));
        }
    }
    let Ok(matrix) = Matrix::from_vec(nr, nc, values) else {
        return Vec::new();
    };
    let (_, cols_of_rows) = kuhn_munkres_min(&matrix);
    let mut out = Vec::new();
    for (i, j) in cols_of_rows.into_iter().enumerate() {
        let (row, col) = if transpose { (j, i) } else { (i, j) };
        if let Some(cost) = m.get(row, col) {
            out.push(Pair { row, col, cost });
        }
    }
    out.sort_by_key(|p| (p.row, p.col));
    out
}

/// Greedy matching: allowed pairs in increasing cost, each taken when its row and column are
/// still free (ties broken by row, then column).
pub fn greedy_assignment(m: &CostMatrix) -> Vec<Pair> {
    let mut pairs: Vec<Pair> = (0..m.rows)
        .flat_map(|row| (0..m.cols).filter_map(move |col| m.get(row, col).map(|cost| Pair { row, col, cost })))
        .collect();
    pairs.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.row.cmp(&b.row)).then(a.col.cmp(&b.col)));
    let mut row_used = vec![false; m.rows];
    let mut col_used = vec![false; m.cols];
    let mut out = Vec::new();
    for p in pairs {
        if !row_used[p.row] && !col_used[p.col] {
            row_used[p.row] = true;
            col_used[p.col] = true;
            out.push(p);
        }
    }
    out.sort_by_key(|p| (p.row, p.col));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn global_beats_greedy_and_respects_forbidden_pairs() {
        // Greedy takes (0,0)=1 then (1,1)=10; the optimum is (0,1)+(1,0) = 2+2.
        let m = CostMatrix::from_fn(2, 2, |r, c| Some([[1.0, 2.0], [2.0, 10.0]][r][c]));
        let best = min_cost_assignment(&m);
        assert_eq!(best.iter().map(|p| (p.row, p.col)).collect::<Vec<_>>(), vec![(0, 1), (1, 0)]);
        let greedy = greedy_assignment(&m);
        assert_eq!(greedy.iter().map(|p| (p.row, p.col)).collect::<Vec<_>>(), vec![(0, 0), (1, 1)]);
        // Rectangular with a forbidden pair: row 1 may only take column 2.
        let m = CostMatrix::from_fn(2, 3, |r, c| if r == 1 && c != 2 { None } else { Some(c as f64) });
        let best = min_cost_assignment(&m);
        assert_eq!(best.iter().map(|p| (p.row, p.col)).collect::<Vec<_>>(), vec![(0, 0), (1, 2)]);
        // More rows than columns, everything forbidden but one pair.
        let m = CostMatrix::from_fn(3, 1, |r, _| (r == 2).then_some(0.5));
        assert_eq!(min_cost_assignment(&m), vec![Pair { row: 2, col: 0, cost: 0.5 }]);
        assert!(min_cost_assignment(&CostMatrix::forbidden(2, 2)).is_empty());
    }
}
