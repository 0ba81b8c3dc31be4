//! Safe views over the host-owned buffers that cross the ABI.

use crate::abi::{MatMutRaw, MatRefRaw};

/// A column-major mutable matrix view into a host-owned buffer.
///
/// Out-of-range indices panic (inside a trampoline that is caught and reported as an error
/// naming the plugin), so a plugin bug can never write outside the buffer.
pub struct MatMut<'a> {
    data: &'a mut [f64],
    rows: usize,
    cols: usize,
    stride: usize,
}

impl<'a> MatMut<'a> {
    /// Wraps a raw view.
    ///
    /// # Safety
    /// `raw` must describe a writable buffer of at least `(cols-1)*col_stride + rows`
    /// elements (or any pointer when `rows * cols == 0`), alive and unaliased for `'a`.
    pub unsafe fn from_raw(raw: MatMutRaw) -> Self {
        let len = if raw.rows == 0 || raw.cols == 0 {
            0
        } else {
            (raw.cols - 1) * raw.col_stride + raw.rows
        };
        let data = if len == 0 {
            &mut [][..]
        } else {
            core::slice::from_raw_parts_mut(raw.ptr, len)
        };
        MatMut {
            data,
            rows: raw.rows,
            cols: raw.cols,
            stride: raw.col_stride,
        }
    }

    /// Wraps a column-major slice with `rows` rows (stride = rows).
    pub fn from_slice(data: &'a mut [f64], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "slice too short for {rows}×{cols}"
        );
        MatMut {
            data,
            rows,
            cols,
            stride: rows,
        }
    }

    /// The elements as one column-major slice: columns `stride` apart (the host's
    /// Jacobian buffers have stride = rows, so this is the plain 6 × n block).
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        self.data
    }

    /// The column stride.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
    fn idx(&self, r: usize, c: usize) -> usize {
        assert!(
            r < self.rows && c < self.cols,
            "matrix index ({r}, {c}) out of range for {}×{}",
            self.rows,
            self.cols
        );
        r + c * self.stride
    }
    /// Element (r, c).
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[self.idx(r, c)]
    }
    /// Sets element (r, c).
    pub fn set(&mut self, r: usize, c: usize, v: f64) {
        let i = self.idx(r, c);
        self.data[i] = v;
    }
    /// Sets every element to `v`.
    pub fn fill(&mut self, v: f64) {
        for c in 0..self.cols {
            let s = c * self.stride;
            self.data[s..s + self.rows].fill(v);
        }
    }
    /// Sets row `r` from a slice of `cols` values.
    pub fn set_row(&mut self, r: usize, values: &[f64]) {
        assert_eq!(values.len(), self.cols, "row length");
        for (c, v) in values.iter().enumerate() {
            self.set(r, c, *v);
        }
    }
    /// Row `r` from a function of the column: `g.set_row_with(0, |c| dot(&n, &j.linear(c)))`.
    pub fn set_row_with(&mut self, r: usize, mut f: impl FnMut(usize) -> f64) {
        for c in 0..self.cols {
            self.set(r, c, f(c));
        }
    }
    /// Column `c` as a mutable slice of `rows` values.
    pub fn col_mut(&mut self, c: usize) -> &mut [f64] {
        assert!(c < self.cols, "column {c} out of range");
        let s = c * self.stride;
        &mut self.data[s..s + self.rows]
    }
}

/// A column-major read-only matrix view into a host-owned buffer.
#[derive(Clone, Copy)]
pub struct MatRef<'a> {
    data: &'a [f64],
    rows: usize,
    cols: usize,
    stride: usize,
}

impl<'a> MatRef<'a> {
    /// Wraps a raw view.
    ///
    /// # Safety
    /// As [`MatMut::from_raw`], read-only.
    pub unsafe fn from_raw(raw: MatRefRaw) -> Self {
        let len = if raw.rows == 0 || raw.cols == 0 {
            0
        } else {
            (raw.cols - 1) * raw.col_stride + raw.rows
        };
        let data = if len == 0 {
            &[][..]
        } else {
            core::slice::from_raw_parts(raw.ptr, len)
        };
        MatRef {
            data,
            rows: raw.rows,
            cols: raw.cols,
            stride: raw.col_stride,
        }
    }
    /// Wraps a column-major slice with `rows` rows.
    pub fn from_slice(data: &'a [f64], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "slice too short for {rows}×{cols}"
        );
        MatRef {
            data,
            rows,
            cols,
            stride: rows,
        }
    }
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Element (r, c).
    pub fn get(&self, r: usize, c: usize) -> f64 {
        assert!(
            r < self.rows && c < self.cols,
            "matrix index ({r}, {c}) out of range for {}×{}",
            self.rows,
            self.cols
        );
        self.data[r + c * self.stride]
    }
    /// Column `c`.
    pub fn col(&self, c: usize) -> &'a [f64] {
        assert!(c < self.cols, "column {c} out of range");
        let s = c * self.stride;
        &self.data[s..s + self.rows]
    }
    /// Rows 0..3 of column `c`: of a twist Jacobian, the linear velocity `v` (m/s per unit
    /// rate of joint `c`).
    pub fn linear(&self, c: usize) -> [f64; 3] {
        let col = self.col(c);
        assert!(
            col.len() >= 3,
            "a {}-row matrix has no linear part",
            self.rows
        );
        [col[0], col[1], col[2]]
    }
    /// Rows 3..6 of column `c`: of a twist Jacobian, the angular velocity `ω` (rad/s per
    /// unit rate of joint `c`).
    pub fn angular(&self, c: usize) -> [f64; 3] {
        let col = self.col(c);
        assert!(
            col.len() >= 6,
            "a {}-row matrix has no angular part",
            self.rows
        );
        [col[3], col[4], col[5]]
    }
}

/// A rigid transform read from a column-major 4×4 pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation, row-major: `rotation[r][c]`.
    pub rotation: [[f64; 3]; 3],
    /// Translation, m.
    pub translation: [f64; 3],
}

impl Default for Pose {
    /// The identity.
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
    };
    /// Reads a column-major 4×4.
    pub fn from_column_major(m: &[f64]) -> Pose {
        let mut rotation = [[0.0; 3]; 3];
        for (r, row) in rotation.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m[r + 4 * c];
            }
        }
        Pose {
            rotation,
            translation: [m[12], m[13], m[14]],
        }
    }
    /// Writes a column-major 4×4.
    pub fn write_column_major(&self, m: &mut [f64]) {
        for r in 0..3 {
            for c in 0..3 {
                m[r + 4 * c] = self.rotation[r][c];
            }
            m[3 + 4 * r] = 0.0;
            m[12 + r] = self.translation[r];
        }
        m[15] = 1.0;
    }
    /// Column `c` of the rotation (the frame's axis `c` in the parent frame).
    pub fn axis(&self, c: usize) -> [f64; 3] {
        [
            self.rotation[0][c],
            self.rotation[1][c],
            self.rotation[2][c],
        ]
    }
    /// Maps a point given in this frame into the parent frame.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let mut out = self.translation;
        for (r, o) in out.iter_mut().enumerate() {
            for (c, pc) in p.iter().enumerate() {
                *o += self.rotation[r][c] * pc;
            }
        }
        out
    }
    /// Rotates a vector given in this frame into the parent frame.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (r, o) in out.iter_mut().enumerate() {
            for (c, vc) in v.iter().enumerate() {
                *o += self.rotation[r][c] * vc;
            }
        }
        out
    }
}
