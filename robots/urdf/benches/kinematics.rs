//! Evaluation time of the Panda chain (tests/urdf/panda.urdf, panda_link0 → panda_link8,
//! 7 joints): the tool's pose and Jacobian alone, with one link frame, with all 9 frames;
//! and the load time of that URDF and of a generated 10.6 MB one (22 000 links, once).
//!
//! `cargo bench -p fulcrum-robot-urdf`

use std::hint::black_box;
use std::path::PathBuf;

use divan::Bencher;
use fulcrum_robot_urdf::{FrameOut, UrdfChain};

const Q: [f64; 7] = [0.3, -0.4, 0.5, -1.6, 0.2, 1.9, -0.7];

fn panda_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/urdf/panda.urdf")
}

fn panda() -> UrdfChain {
    UrdfChain::load(&panda_path(), "panda_link0", "panda_link8", None).expect("panda.urdf")
}

/// A chain of `n` links, alternately revolute and fixed joints, with inertials and visuals
/// (22 000 links: about 10.6 MB).
fn big_urdf(n: usize) -> String {
    let mut s = String::from("<robot name=\"big\">\n");
    for i in 0..n {
        s.push_str(&format!(
            "<link name=\"l{i}\"><inertial><origin xyz=\"0.01 0.02 0.03\" rpy=\"0 0 0\"/>\
             <mass value=\"1.5\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" \
             iyz=\"0\" izz=\"0.01\"/></inertial><visual><origin xyz=\"0 0 0.05\" rpy=\"0 0 0\"/>\
             <geometry><cylinder radius=\"0.02\" length=\"0.1\"/></geometry></visual></link>\n"
        ));
    }
    for i in 1..n {
        let (kind, extra) = if i % 2 == 1 {
            ("revolute", "<axis xyz=\"0 0 1\"/><limit lower=\"-2\" upper=\"2\" effort=\"1\" velocity=\"1\"/>")
        } else {
            ("fixed", "")
        };
        s.push_str(&format!(
            "<joint name=\"j{i}\" type=\"{kind}\"><parent link=\"l{}\"/><child link=\"l{i}\"/>\
             <origin xyz=\"0.0001 0.0002 0.00005\" rpy=\"0.0001 0.0001 -0.0002\"/>{extra}</joint>\n",
            i - 1
        ));
    }
    s.push_str("</robot>\n");
    s
}

fn main() {
    divan::main();
}

const BIG: usize = 22_000;

/// Loading a 10.6 MB URDF (one run: it takes seconds).
#[divan::bench(sample_count = 1, sample_size = 1)]
fn load_10mb(b: Bencher) {
    b.with_inputs(|| big_urdf(BIG)).bench_local_values(|text| {
        UrdfChain::from_str(&text, "big", "l0", &format!("l{}", BIG - 1), None).expect("big")
    });
}

/// The urdf-rs part of `load_10mb`.
#[divan::bench(sample_count = 1, sample_size = 1)]
fn load_10mb_urdf_rs_only(b: Bencher) {
    b.with_inputs(|| big_urdf(BIG))
        .bench_local_values(|text| urdf_rs::read_from_string(&text).expect("big"));
}

/// Tool pose and Jacobian of the 10.6 MB URDF's chain (11 000 joints).
#[divan::bench(sample_count = 10)]
fn tool_10mb_chain(b: Bencher) {
    let chain = UrdfChain::from_str(&big_urdf(BIG), "big", "l0", &format!("l{}", BIG - 1), None)
        .expect("big");
    let q = vec![0.001; chain.joints().len()];
    let mut pose = [0.0; 16];
    let mut jac = vec![0.0; 6 * q.len()];
    b.bench_local(|| {
        chain.evaluate(black_box(&q), &mut pose, &mut jac, &mut []);
        black_box((&pose, &jac));
    });
}

#[divan::bench]
fn tool(b: Bencher) {
    let chain = panda();
    let mut pose = [0.0; 16];
    let mut jac = [0.0; 42];
    b.bench_local(|| {
        chain.evaluate(black_box(&Q), &mut pose, &mut jac, &mut []);
        black_box((&pose, &jac));
    });
}

#[divan::bench]
fn tool_and_one_frame(b: Bencher) {
    let chain = panda();
    let mut pose = [0.0; 16];
    let mut jac = [0.0; 42];
    let mut fpose = [0.0; 16];
    let mut fjac = [0.0; 42];
    let mut req = [FrameOut {
        index: 5,
        pose: &mut fpose,
        jacobian: &mut fjac,
    }];
    b.bench_local(|| {
        chain.evaluate(black_box(&Q), &mut pose, &mut jac, &mut req);
        black_box((&pose, &jac, &req));
    });
}

#[divan::bench]
fn tool_and_all_9_frames(b: Bencher) {
    let chain = panda();
    let mut pose = [0.0; 16];
    let mut jac = [0.0; 42];
    let mut fposes = [[0.0; 16]; 9];
    let mut fjacs = [[0.0; 42]; 9];
    let mut req: Vec<FrameOut<'_>> = fposes
        .iter_mut()
        .zip(fjacs.iter_mut())
        .enumerate()
        .map(|(index, (pose, jac))| FrameOut {
            index,
            pose,
            jacobian: jac,
        })
        .collect();
    b.bench_local(|| {
        chain.evaluate(black_box(&Q), &mut pose, &mut jac, &mut req);
        black_box((&pose, &jac, &req));
    });
}

#[divan::bench(sample_count = 20)]
fn load_panda() -> UrdfChain {
    panda()
}
