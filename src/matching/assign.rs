//! One-to-one assignment (Hungarian, `pathfinding::kuhn_munkres`) on integer scores.

use pathfinding::matrix::Matrix;
use pathfinding::prelude::kuhn_munkres;

/// Maximises the total score of a one-to-one assignment of rows to columns; returns the
/// `(row, column)` pairs whose score is positive.
pub fn max_assignment(scores: &[Vec<i64>]) -> Vec<(usize, usize)> {
    let rows = scores.len();
    let cols = scores.first().map(|r| r.len()).unwrap_or(0);
    if rows == 0 || cols == 0 {
        return Vec::new();
    }
    // kuhn_munkres needs rows ≤ columns: transpose when needed.
    let transpose = rows > cols;
    let (n, m) = if transpose { (cols, rows) } else { (rows, cols) };
    let data: Vec<i64> = if transpose {
        (0..n).flat_map(|i| scores.iter().map(move |row| row[i])).collect()
    } else {
        scores.iter().flat_map(|row| row.iter().copied()).collect()
    };
    let matrix = Matrix::from_vec(n, m, data).expect("matrix sizes agree");
    let (_, assignment) = kuhn_munkres(&matrix);
    assignment
        .into_iter()
        .enumerate()
        .map(|(i, j)| if transpose { (j, i) } else { (i, j) })
        .filter(|(r, c)| scores[*r][*c] > 0)
        .collect()
}
