//! The precomputed chain and its evaluation: one forward pass, no allocation for up to
//! [`STACK_FRAMES`] requested frames.
//!
//! Each moving joint (a state joint or a mimic) is an [`Element`]: a constant transform
//! (the fixed joints since the previous element, its own origin, and a rotation taking
//! its axis to z) followed by a rotation about (or slide along) local z. With the axis on
//! z, the motion is a 2×3 update and the axis in base axes is a column of the running
//! rotation.
//!
//! The Jacobian is accumulated in place during the pass: column j holds ω_j = Σ m·a and,
//! in the v slots, c_j = Σ −m·(a × p) (revolute) or Σ m·a (prismatic) over the elements
//! driven by joint j (m = 1, or the mimic multiplier). Once the tool position p_t is
//! known, v_j = c_j + ω_j × p_t = Σ m·a × (p_t − p). A link frame uses the partial sums
//! at its place on the chain, with its own position: so the columns of joints beyond it
//! are exactly 0 (unless a mimic before it follows them), and no per-joint storage is
//! needed.
//!
//! Sines and cosines come from `math::sin_cos` (one shared range reduction), computed a
//! chunk of elements ahead of the serial transform pass so that they overlap it.

use crate::math::{cross, Transform};
use crate::model::FrameOut;

/// Where the requested link frames go: a list of [`FrameOut`]s, or the plugin ABI's flat
/// buffers (indices, 16 per pose, 6 × n per Jacobian), so that neither allocates.
pub(crate) trait FrameSink {
    fn len(&self) -> usize;
    fn index(&self, i: usize) -> usize;
    fn jacobian_len(&self, i: usize) -> usize;
    fn pose_mut(&mut self, i: usize) -> &mut [f64];
    fn jacobian_mut(&mut self, i: usize) -> &mut [f64];
    fn poison(&mut self, i: usize) {
        self.pose_mut(i).fill(f64::NAN);
        self.jacobian_mut(i).fill(f64::NAN);
    }
}

impl FrameSink for [FrameOut<'_>] {
    fn len(&self) -> usize {
        <[FrameOut<'_>]>::len(self)
    }
    fn index(&self, i: usize) -> usize {
        self[i].index
    }
    fn jacobian_len(&self, i: usize) -> usize {
        self[i].jacobian.len()
    }
    fn pose_mut(&mut self, i: usize) -> &mut [f64] {
        &mut self[i].pose[..]
    }
    fn jacobian_mut(&mut self, i: usize) -> &mut [f64] {
        self[i].jacobian
    }
}

/// The ABI's layout: `indices[i]`'s pose at `poses[16 i..]`, its Jacobian at
/// `jacobians[6 n i..]`.
pub(crate) struct Flat<'a> {
    pub indices: &'a [usize],
    pub poses: &'a mut [f64],
    pub jacobians: &'a mut [f64],
    pub n: usize,
}

impl FrameSink for Flat<'_> {
    fn len(&self) -> usize {
        let by_jacobians = match self.n {
            0 => usize::MAX,
            n => self.jacobians.len() / (6 * n),
        };
        self.indices
            .len()
            .min(self.poses.len() / 16)
            .min(by_jacobians)
    }
    fn index(&self, i: usize) -> usize {
        self.indices[i]
    }
    fn jacobian_len(&self, _i: usize) -> usize {
        6 * self.n
    }
    fn pose_mut(&mut self, i: usize) -> &mut [f64] {
        &mut self.poses[16 * i..16 * i + 16]
    }
    fn jacobian_mut(&mut self, i: usize) -> &mut [f64] {
        let m = 6 * self.n;
        &mut self.jacobians[m * i..m * (i + 1)]
    }
}

/// Requested frames ordered on the stack up to this many (more: one small allocation).
const STACK_FRAMES: usize = 16;

/// Elements whose sines and cosines are computed together, ahead of their transforms.
const CHUNK: usize = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Motion {
    /// Rotation about local z.
    Rotate,
    /// Slide along local z.
    Slide,
}

/// One moving joint of the chain.
#[derive(Debug, Clone)]
pub(crate) struct Element {
    /// From the previous element's moved frame (or the base) to this joint's frame, with
    /// the axis on z.
    pub fixed: Transform,
    pub motion: Motion,
    /// The state joint driving it (its column).
    pub state: usize,
    /// q_element = multiplier · q[state] + offset (1 and 0 unless a mimic).
    pub multiplier: f64,
    pub offset: f64,
}

/// Where a chain link sits: after the first `after` elements, then a constant transform.
#[derive(Debug, Clone)]
pub(crate) struct FrameSpec {
    pub after: usize,
    pub offset: Transform,
}

#[derive(Debug, Clone)]
pub(crate) struct Kinematics {
    pub n: usize,
    pub elements: Vec<Element>,
    /// From the last element's moved frame (or the base) to the tool.
    pub tail: Transform,
    /// One per chain link, base to tip.
    pub frames: Vec<FrameSpec>,
}

impl Kinematics {
    pub fn evaluate<S: FrameSink + ?Sized>(
        &self,
        q: &[f64],
        tool_pose: &mut [f64; 16],
        tool_jacobian: &mut [f64],
        frames: &mut S,
    ) {
        let n = self.n;
        if q.len() != n || tool_jacobian.len() != 6 * n {
            tool_pose.fill(f64::NAN);
            tool_jacobian.fill(f64::NAN);
            for i in 0..frames.len() {
                frames.poison(i);
            }
            return;
        }
        let mut stack = [0usize; STACK_FRAMES];
        let mut heap = Vec::new();
        let order = self.order_frames(frames, &mut stack, &mut heap);

        tool_jacobian.fill(0.0);
        let mut t = Transform::IDENTITY;
        // The next requested frame (in `order`) and how many elements precede it.
        let mut next = 0;
        let mut due = self.due(frames, order, next);
        if due == 0 {
            due = self.emit_frames(0, &t, tool_jacobian, frames, order, &mut next);
        }
        // In chunks: first the chunk's sines and cosines (independent of each other, so
        // they overlap in the pipeline), then the serial pass through its transforms.
        for (ci, chunk) in self.elements.chunks(CHUNK).enumerate() {
            let mut sc = [(0.0, 0.0); CHUNK];
            for (k, e) in chunk.iter().enumerate() {
                let qe = e.multiplier * q[e.state] + e.offset;
                sc[k] = match e.motion {
                    Motion::Rotate => crate::math::sin_cos(qe),
                    Motion::Slide => (qe, 0.0),
                };
            }
            for (k, e) in chunk.iter().enumerate() {
                // The first product is with the identity: skip it.
                t = if ci == 0 && k == 0 {
                    e.fixed
                } else {
                    t.mul(&e.fixed)
                };
                let col = &mut tool_jacobian[6 * e.state..6 * e.state + 6];
                advance(&mut t, e, sc[k], col);
                let after = ci * CHUNK + k + 1;
                if after == due {
                    due = self.emit_frames(after, &t, tool_jacobian, frames, order, &mut next);
                }
            }
        }
        let tool = t.mul(&self.tail);
        tool.write_column_major(tool_pose);
        for col in tool_jacobian.chunks_exact_mut(6) {
            let w = cross([col[3], col[4], col[5]], tool.p);
            for k in 0..3 {
                col[k] += w[k];
            }
        }
    }

    /// The valid requested frames, as indices into `frames` sorted by place on the chain
    /// (so one forward pass serves them all); invalid ones get NaN now.
    fn order_frames<'s, S: FrameSink + ?Sized>(
        &self,
        frames: &mut S,
        stack: &'s mut [usize; STACK_FRAMES],
        heap: &'s mut Vec<usize>,
    ) -> &'s [usize] {
        let mut len = 0;
        for i in 0..frames.len() {
            if frames.index(i) >= self.frames.len() || frames.jacobian_len(i) != 6 * self.n {
                frames.poison(i);
                continue;
            }
            if len < STACK_FRAMES {
                stack[len] = i;
            } else {
                if heap.is_empty() {
                    heap.extend_from_slice(&stack[..]);
                }
                heap.push(i);
            }
            len += 1;
        }
        if len > STACK_FRAMES {
            heap.sort_unstable_by_key(|i| frames.index(*i));
            &heap[..]
        } else {
            // Insertion sort: a few elements, often already in order.
            let s = &mut stack[..len];
            for i in 1..len {
                let mut k = i;
                while k > 0 && frames.index(s[k - 1]) > frames.index(s[k]) {
                    s.swap(k - 1, k);
                    k -= 1;
                }
            }
            s
        }
    }

    /// How many elements precede the requested frame `order[next]` (none left: MAX).
    fn due<S: FrameSink + ?Sized>(&self, frames: &S, order: &[usize], next: usize) -> usize {
        match order.get(next) {
            Some(&i) => self.frames[frames.index(i)].after,
            None => usize::MAX,
        }
    }

    /// Writes the requested frames that sit after `after` elements; `t` is the running
    /// transform there and `partial` the Jacobian sums so far. Returns the next `due`.
    fn emit_frames<S: FrameSink + ?Sized>(
        &self,
        after: usize,
        t: &Transform,
        partial: &[f64],
        frames: &mut S,
        order: &[usize],
        next: &mut usize,
    ) -> usize {
        while let Some(&i) = order.get(*next) {
            let spec = &self.frames[frames.index(i)];
            if spec.after != after {
                return spec.after;
            }
            let pose = t.mul(&spec.offset);
            let mut m = [0.0; 16];
            pose.write_column_major(&mut m);
            frames.pose_mut(i).copy_from_slice(&m);
            for (o, c) in frames
                .jacobian_mut(i)
                .chunks_exact_mut(6)
                .zip(partial.chunks_exact(6))
            {
                let w = [c[3], c[4], c[5]];
                let x = cross(w, pose.p);
                o[0] = c[0] + x[0];
                o[1] = c[1] + x[1];
                o[2] = c[2] + x[2];
                o[3] = w[0];
                o[4] = w[1];
                o[5] = w[2];
            }
            *next += 1;
        }
        usize::MAX
    }
}

/// Moves `t` (at element `e`'s joint frame) through the joint's motion, given (sin, cos)
/// of its angle or (its slide, 0), and adds its part to its state joint's column.
#[inline(always)]
fn advance(t: &mut Transform, e: &Element, (s, c): (f64, f64), col: &mut [f64]) {
    let m = e.multiplier;
    let a = t.z_axis();
    match e.motion {
        Motion::Rotate => {
            let x = cross(a, t.p);
            for r in 0..3 {
                col[r] -= m * x[r];
                col[3 + r] += m * a[r];
            }
            t.rotate_about_local_z(s, c);
        }
        Motion::Slide => {
            for r in 0..3 {
                col[r] += m * a[r];
            }
            t.slide_along_local_z(s);
        }
    }
}
