//! One test per edge case of loading: mimic, continuous, fixed-only, unknown link, base
//! not an ancestor, missing axis, floating joint, cycles and two parents, a 10 MB file,
//! not XML, a missing file (and a few more refusals).

mod common;

use std::path::PathBuf;
use std::time::Instant;

use common::{all_frames, eval, fd_twist, random_state, urdf_dir, worst_fd_error, Rng};
use fulcrum_robot_urdf::{JointKind, UrdfChain, UrdfError};

fn robot(body: &str) -> String {
    format!("<?xml version=\"1.0\"?>\n<robot name=\"t\">\n{body}\n</robot>\n")
}

fn links(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("<link name=\"{n}\"/>\n"))
        .collect()
}

/// A joint element; `extra` goes inside (axis, limit, mimic).
fn joint(name: &str, kind: &str, parent: &str, child: &str, origin: &str, extra: &str) -> String {
    format!(
        "<joint name=\"{name}\" type=\"{kind}\"><parent link=\"{parent}\"/>\
         <child link=\"{child}\"/>{origin}{extra}</joint>\n"
    )
}

const LIMIT: &str = "<limit lower=\"-2\" upper=\"2\" effort=\"1\" velocity=\"1.5\"/>";

fn load(text: &str, base: &str, tip: &str) -> Result<UrdfChain, UrdfError> {
    UrdfChain::from_str(text, "test.urdf", base, tip, None)
}

fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("fulcrum-urdf-{}-{name}", std::process::id()))
}

/// Link a → (j1, revolute z) → b → (j2, revolute x, mimic j1 ×2 + 0.1) → c →
/// (j3, prismatic) → d. With `mimic = false` the same chain with j2 free.
fn mimic_robot(mimic: bool) -> String {
    let m = if mimic {
        "<mimic joint=\"j1\" multiplier=\"2\" offset=\"0.1\"/>"
    } else {
        ""
    };
    robot(&format!(
        "{}{}{}{}",
        links(&["a", "b", "c", "d"]),
        joint(
            "j1",
            "revolute",
            "a",
            "b",
            "<origin xyz=\"0 0 0.3\"/>",
            &format!("<axis xyz=\"0 0 1\"/>{LIMIT}")
        ),
        joint(
            "j2",
            "revolute",
            "b",
            "c",
            "<origin xyz=\"0.2 0 0\" rpy=\"0.1 0.2 0.3\"/>",
            &format!("<axis xyz=\"1 0 0\"/>{LIMIT}{m}")
        ),
        joint(
            "j3",
            "prismatic",
            "c",
            "d",
            "<origin xyz=\"0 0.25 0\"/>",
            &format!("<axis xyz=\"0.6 0 0.8\"/>{LIMIT}")
        ),
    ))
}

#[test]
fn mimic_doubles_its_source() {
    let chain = load(&mimic_robot(true), "a", "d").unwrap();
    let free = load(&mimic_robot(false), "a", "d").unwrap();
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["j1", "j3"]);
    // The pose is the free chain's with q2 = 2 q1 + 0.1.
    let (q1, q3) = (0.4, 0.07);
    let qf = |q1: f64| [q1, 2.0 * q1 + 0.1, q3];
    let (tool, frames) = eval(&chain, &[q1, q3], &all_frames(&chain));
    let (free_tool, free_frames) = eval(&free, &qf(q1), &all_frames(&free));
    for i in 0..16 {
        assert!((tool.pose[i] - free_tool.pose[i]).abs() < 1e-15);
    }
    // Column of j1 against central differences of the free chain with the mimic driven
    // (q2 moves twice as fast), for the tool and every frame.
    let h = 1e-6;
    let (tp, fp) = eval(&free, &qf(q1 + h), &all_frames(&free));
    let (tm, fm) = eval(&free, &qf(q1 - h), &all_frames(&free));
    let mut worst: f64 = 0.0;
    let targets = std::iter::once((&tool, &tp, &tm)).chain(
        frames
            .iter()
            .zip(fp.iter().zip(fm.iter()))
            .map(|(f, (p, m))| (f, p, m)),
    );
    for (ours, plus, minus) in targets {
        let fd = fd_twist(plus, minus, 2.0 * h);
        for row in 0..6 {
            worst = worst.max((fd[row] - ours.j(row, 0)).abs());
        }
    }
    println!("mimic: worst FD error of the source column {worst:.2e}");
    assert!(worst < 1e-8, "{worst}");
    // The column is not the free chain's j1 column alone: the mimic's part is in it.
    let d = (0..6)
        .map(|r| (tool.j(r, 0) - free_tool.j(r, 0)).abs())
        .fold(0.0, f64::max);
    assert!(d > 0.1);
    // And j3's column is the free chain's third.
    for r in 0..6 {
        assert!((tool.j(r, 1) - free_tool.j(r, 2)).abs() < 1e-15);
    }
    let _ = free_frames;
}

#[test]
fn mimic_of_a_mimic_resolves_and_bad_sources_are_refused() {
    // j2 mimics j2b (off the chain), which mimics j1: q2 = 3·(2·q1 + 0.1) − 0.2.
    let text = mimic_robot(false).replace(
        "</robot>",
        &format!(
            "<link name=\"e\"/>{}</robot>",
            joint(
                "j2b",
                "revolute",
                "a",
                "e",
                "",
                &format!("{LIMIT}<mimic joint=\"j1\" multiplier=\"2\" offset=\"0.1\"/>")
            )
        ),
    );
    let chained = text.replace(
        "<axis xyz=\"1 0 0\"/>",
        "<axis xyz=\"1 0 0\"/><mimic joint=\"j2b\" multiplier=\"3\" offset=\"-0.2\"/>",
    );
    let chain = load(&chained, "a", "d").unwrap();
    let free = load(&mimic_robot(false), "a", "d").unwrap();
    let (a, _) = eval(&chain, &[0.3, 0.1], &[]);
    let (b, _) = eval(&free, &[0.3, 3.0 * (2.0 * 0.3 + 0.1) - 0.2, 0.1], &[]);
    for i in 0..16 {
        assert!((a.pose[i] - b.pose[i]).abs() < 1e-14);
    }
    // A mimic of a joint off the chain that moves by itself.
    let off = text
        .replace("<mimic joint=\"j1\"", "<mimicx joint=\"j1\"")
        .replace(
            "<axis xyz=\"1 0 0\"/>",
            "<axis xyz=\"1 0 0\"/><mimic joint=\"j2b\"/>",
        );
    let e = load(&off, "a", "d").unwrap_err();
    assert!(
        matches!(&e, UrdfError::MimicSourceOffChain { joint, source } if joint == "j2" && source == "j2b"),
        "{e}"
    );
    assert!(e.to_string().contains("j2b"));
    // A loop of mimics, and an unknown source.
    let looped = text
        .replace("<mimic joint=\"j1\"", "<mimic joint=\"j2\"")
        .replace(
            "<axis xyz=\"1 0 0\"/>",
            "<axis xyz=\"1 0 0\"/><mimic joint=\"j2b\"/>",
        );
    let e = load(&looped, "a", "d").unwrap_err();
    assert!(matches!(e, UrdfError::MimicCycle { .. }), "{e}");
    let unknown = mimic_robot(true).replace("joint=\"j1\" multiplier", "joint=\"nope\" multiplier");
    let e = load(&unknown, "a", "d").unwrap_err();
    assert!(
        matches!(&e, UrdfError::MimicUnknownSource { source, .. } if source == "nope"),
        "{e}"
    );
}

#[test]
fn continuous_joint_has_infinite_limits() {
    let text = robot(&format!(
        "{}{}",
        links(&["a", "b"]),
        joint(
            "wheel",
            "continuous",
            "a",
            "b",
            "<origin xyz=\"0 0 1\"/>",
            "<axis xyz=\"0 1 0\"/><limit effort=\"1\" velocity=\"4\"/>"
        )
    ));
    let chain = load(&text, "a", "b").unwrap();
    let j = &chain.joints()[0];
    assert_eq!(j.kind, JointKind::Continuous);
    assert_eq!(
        (j.lower, j.upper, j.max_speed),
        (f64::NEG_INFINITY, f64::INFINITY, 4.0)
    );
    assert!(chain.warnings().is_empty(), "{:?}", chain.warnings());
    // Any angle works, 2π-periodic.
    let (a, _) = eval(&chain, &[0.5 + 40.0 * std::f64::consts::PI], &[]);
    let (b, _) = eval(&chain, &[0.5], &[]);
    for i in 0..16 {
        assert!((a.pose[i] - b.pose[i]).abs() < 1e-12);
    }
    // Without <limit> (allowed for continuous): unbounded speed, with a warning.
    let bare = text.replace("<limit effort=\"1\" velocity=\"4\"/>", "");
    let chain = load(&bare, "a", "b").unwrap();
    assert_eq!(chain.joints()[0].max_speed, f64::INFINITY);
    assert_eq!(chain.warnings().len(), 1);
    assert!(
        chain.warnings()[0].contains("wheel"),
        "{:?}",
        chain.warnings()
    );
}

#[test]
fn velocity_zero_warns_and_missing_limit_is_refused() {
    let lim0 = "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"0\"/>";
    let text = robot(&format!(
        "{}{}",
        links(&["a", "b"]),
        joint(
            "j",
            "prismatic",
            "a",
            "b",
            "",
            &format!("<axis xyz=\"0 0 1\"/>{lim0}")
        )
    ));
    let chain = load(&text, "a", "b").unwrap();
    assert_eq!(chain.joints()[0].max_speed, f64::INFINITY);
    assert_eq!(
        (chain.joints()[0].lower, chain.joints()[0].upper),
        (-1.0, 1.0)
    );
    assert!(chain.warnings()[0].contains("`j`"));
    let e = load(&text.replace(lim0, ""), "a", "b").unwrap_err();
    assert!(
        matches!(&e, UrdfError::MissingLimit { joint, .. } if joint == "j"),
        "{e}"
    );
    let e = load(
        &text.replace("lower=\"-1\" upper=\"1\"", "lower=\"1\" upper=\"-1\""),
        "a",
        "b",
    )
    .unwrap_err();
    assert!(matches!(e, UrdfError::BadLimits { .. }), "{e}");
    let e = load(&text.replace("lower=\"-1\"", "lower=\"nan\""), "a", "b").unwrap_err();
    assert!(
        matches!(&e, UrdfError::NonFinite { joint, .. } if joint == "j"),
        "{e}"
    );
}

#[test]
fn fixed_only_chain_has_no_joints() {
    let path = urdf_dir().join("panda.urdf");
    let chain = UrdfChain::load(&path, "panda_link7", "panda_hand_tcp", None).unwrap();
    assert!(chain.joints().is_empty());
    assert_eq!(
        chain.frames(),
        ["panda_link7", "panda_link8", "panda_hand", "panda_hand_tcp"]
    );
    let (tool, frames) = eval(&chain, &[], &all_frames(&chain));
    assert!(tool.jac.is_empty() && frames.iter().all(|f| f.jac.is_empty()));
    // link7 → tcp: z 0.107 + 0.1034, yaw −π/4.
    let (c, s) = (
        std::f64::consts::FRAC_PI_4.cos(),
        -std::f64::consts::FRAC_PI_4.sin(),
    );
    let expect = [
        c,
        s,
        0.,
        0.,
        -s,
        c,
        0.,
        0.,
        0.,
        0.,
        1.,
        0.,
        0.,
        0.,
        0.107 + 0.1034,
        1.,
    ];
    for i in 0..16 {
        assert!(
            (tool.pose[i] - expect[i]).abs() < 1e-15,
            "{i}: {:?}",
            tool.pose
        );
    }
    // base == tip: one frame, the identity.
    let chain = UrdfChain::load(&path, "panda_hand", "panda_hand", None).unwrap();
    assert_eq!(chain.frames(), ["panda_hand"]);
    let (tool, _) = eval(&chain, &[], &[]);
    assert_eq!(
        tool.pose,
        [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.]
    );
}

#[test]
fn unknown_link_is_named() {
    let path = urdf_dir().join("panda.urdf");
    let e = UrdfChain::load(&path, "panda_link0", "panda_link88", None).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(&e, UrdfError::UnknownLink { name, known, total, .. }
        if name == "panda_link88" && known.len() == 10 && *total == 13),
        "{e:?}"
    );
    assert!(
        msg.contains("panda_link88") && msg.contains("panda_link0") && msg.contains("panda.urdf"),
        "{msg}"
    );
}

#[test]
fn base_must_be_an_ancestor_of_tip() {
    let path = urdf_dir().join("panda.urdf");
    for (base, tip) in [
        ("panda_link8", "panda_link0"),
        ("panda_leftfinger", "panda_rightfinger"),
    ] {
        let e = UrdfChain::load(&path, base, tip, None).unwrap_err();
        assert!(
            matches!(&e, UrdfError::NotAncestor { base: b, tip: t, root }
            if b == base && t == tip && root == "panda_link0"),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(msg.contains(base) && msg.contains(tip), "{msg}");
    }
    // A branch is fine: only the path counts (the fingers hang off panda_hand).
    let chain = UrdfChain::load(&path, "panda_link0", "panda_leftfinger", None).unwrap();
    assert_eq!(chain.joints().len(), 8);
    let mut rng = Rng::new(7);
    let q = random_state(&chain, &mut rng);
    assert!(worst_fd_error(&chain, &q, 1e-6) < 1e-6);
}

#[test]
fn missing_axis_is_x() {
    let make = |axis: &str| {
        robot(&format!(
            "{}{}",
            links(&["a", "b"]),
            joint(
                "j",
                "revolute",
                "a",
                "b",
                "<origin xyz=\"0 0.5 0\" rpy=\"0.3 0 0\"/>",
                &format!("{axis}{LIMIT}")
            )
        ))
    };
    let bare = load(&make(""), "a", "b").unwrap();
    let x = load(&make("<axis xyz=\"1 0 0\"/>"), "a", "b").unwrap();
    let y = load(&make("<axis xyz=\"0 1 0\"/>"), "a", "b").unwrap();
    let (t_bare, _) = eval(&bare, &[0.7], &[]);
    let (t_x, _) = eval(&x, &[0.7], &[]);
    let (t_y, _) = eval(&y, &[0.7], &[]);
    assert_eq!(t_bare.pose, t_x.pose);
    assert_eq!(t_bare.jac, t_x.jac);
    assert_ne!(t_bare.pose, t_y.pose);
    // ω is the base x axis (the origin's roll leaves x alone).
    assert_eq!(&t_bare.jac[3..6], &[1.0, 0.0, 0.0]);
    // A zero axis is refused.
    let e = load(&make("<axis xyz=\"0 0 0\"/>"), "a", "b").unwrap_err();
    assert!(
        matches!(&e, UrdfError::ZeroAxis { joint, .. } if joint == "j"),
        "{e}"
    );
    // An unnormalized one is normalized.
    let long = load(&make("<axis xyz=\"0 3 0\"/>"), "a", "b").unwrap();
    let (t_long, _) = eval(&long, &[0.7], &[]);
    for i in 0..16 {
        assert!((t_long.pose[i] - t_y.pose[i]).abs() < 1e-15);
    }
}

#[test]
fn floating_joint_on_the_chain_is_refused() {
    let text = robot(&format!(
        "{}{}{}{}",
        links(&["a", "b", "c", "side"]),
        joint(
            "arm",
            "revolute",
            "a",
            "b",
            "",
            &format!("<axis xyz=\"0 0 1\"/>{LIMIT}")
        ),
        joint("free6", "floating", "b", "c", "", ""),
        joint("slider", "planar", "a", "side", "", "<axis xyz=\"0 0 1\"/>"),
    ));
    let e = load(&text, "a", "c").unwrap_err();
    assert!(
        matches!(&e, UrdfError::UnsupportedJoint { joint, kind } if joint == "free6" && kind == "floating"),
        "{e}"
    );
    assert!(e.to_string().contains("free6") && e.to_string().contains("floating"));
    let e = load(&text, "a", "side").unwrap_err();
    assert!(
        matches!(&e, UrdfError::UnsupportedJoint { joint, kind } if joint == "slider" && kind == "planar"),
        "{e}"
    );
    // Off the chain they do not matter.
    let chain = load(&text, "a", "b").unwrap();
    assert_eq!(chain.joints().len(), 1);
}

#[test]
fn cycles_and_two_parents_are_refused() {
    let rev = |n: &str, p: &str, c: &str| {
        joint(
            n,
            "revolute",
            p,
            c,
            "",
            &format!("<axis xyz=\"0 0 1\"/>{LIMIT}"),
        )
    };
    // b is the child of both j1 and j3.
    let two = robot(&format!(
        "{}{}{}{}",
        links(&["a", "b", "c"]),
        rev("j1", "a", "b"),
        rev("j2", "b", "c"),
        rev("j3", "c", "b")
    ));
    let e = load(&two, "a", "c").unwrap_err();
    assert!(
        matches!(&e, UrdfError::TwoParents { link, first, second }
        if link == "b" && first == "j1" && second == "j3"),
        "{e}"
    );
    assert!(e.to_string().contains("`b`"));
    // A loop with one parent per link: b → c → d → b, and no root above the tip.
    let cyc = robot(&format!(
        "{}{}{}{}",
        links(&["b", "c", "d"]),
        rev("j1", "b", "c"),
        rev("j2", "c", "d"),
        rev("j3", "d", "b")
    ));
    for (base, tip) in [("b", "d"), ("zz", "d")] {
        let e = load(&cyc, base, tip).unwrap_err();
        if base == "zz" {
            assert!(matches!(e, UrdfError::UnknownLink { .. }), "{e}");
            continue;
        }
        assert!(
            matches!(&e, UrdfError::Cycle { joints, .. } if joints.len() == 3),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains("j1") && msg.contains("j2") && msg.contains("j3"),
            "{msg}"
        );
    }
    // A self-loop.
    let selfloop = robot(&format!("{}{}", links(&["a"]), rev("j", "a", "a")));
    let e = load(&selfloop, "a", "a").unwrap_err();
    assert!(matches!(e, UrdfError::Cycle { .. }), "{e}");
    // Duplicate names.
    let dup = robot(&format!(
        "{}{}",
        links(&["a", "b", "a"]),
        rev("j", "a", "b")
    ));
    assert!(matches!(
        load(&dup, "a", "b"),
        Err(UrdfError::DuplicateLink { .. })
    ));
}

#[test]
fn non_finite_numbers_are_refused() {
    let text = robot(&format!(
        "{}{}",
        links(&["a", "b"]),
        joint(
            "j",
            "revolute",
            "a",
            "b",
            "<origin xyz=\"0 inf 0\"/>",
            &format!("<axis xyz=\"0 0 1\"/>{LIMIT}")
        )
    ));
    let e = load(&text, "a", "b").unwrap_err();
    assert!(
        matches!(&e, UrdfError::NonFinite { joint, field, .. } if joint == "j" && field == "origin xyz"),
        "{e}"
    );
    let e = load(
        &text.replace("0 inf 0", "0 0 0").replace("0 0 1", "0 NaN 1"),
        "a",
        "b",
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::NonFinite { field, .. } if field == "axis"),
        "{e}"
    );
    let offset = fulcrum_robot_urdf::TipOffset {
        translation: [0.0, f64::NAN, 0.0],
        rpy: [0.0; 3],
    };
    let e = UrdfChain::from_str(
        &text.replace("0 inf 0", "0 0 0"),
        "t",
        "a",
        "b",
        Some(offset),
    )
    .unwrap_err();
    assert!(matches!(e, UrdfError::NonFiniteTipOffset { .. }), "{e}");
}

/// A 22 000-link chain (11 000 revolute, 11 000 fixed, with inertials and visuals) of
/// about 10 MB: it loads, evaluates, and its Jacobian matches finite differences.
#[test]
fn ten_megabyte_urdf_loads() {
    let mut body = String::with_capacity(11 << 20);
    let inertial = "<inertial><origin xyz=\"0.01 0.02 0.03\" rpy=\"0 0 0\"/><mass value=\"1.5\"/>\
        <inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial>";
    let visual =
        "<visual><origin xyz=\"0 0 0.05\" rpy=\"0 0 0\"/><geometry><cylinder radius=\"0.02\" \
        length=\"0.1\"/></geometry></visual>";
    let n_links = 22_000;
    for i in 0..n_links {
        body.push_str(&format!("<link name=\"l{i}\">{inertial}{visual}</link>\n"));
    }
    for i in 1..n_links {
        let kind = if i % 2 == 1 { "revolute" } else { "fixed" };
        let extra = if i % 2 == 1 {
            format!(
                "<axis xyz=\"{} {} 1\"/>{LIMIT}",
                (i % 3) as f64 * 0.5,
                (i % 5) as f64 * 0.25
            )
        } else {
            String::new()
        };
        let origin = format!(
            "<origin xyz=\"0.0001 0.0002 0.00005\" rpy=\"{} 0.0001 -0.0002\"/>",
            (i % 7) as f64 * 1e-4
        );
        body.push_str(&joint(
            &format!("j{i}"),
            kind,
            &format!("l{}", i - 1),
            &format!("l{i}"),
            &origin,
            &extra,
        ));
    }
    let text = robot(&body);
    let path = temp_path("big.urdf");
    std::fs::write(&path, &text).unwrap();
    let t0 = Instant::now();
    let chain = UrdfChain::load(&path, "l0", &format!("l{}", n_links - 1), None);
    let load_time = t0.elapsed();
    let _ = std::fs::remove_file(&path);
    let chain = chain.unwrap();
    assert_eq!(chain.joints().len(), 11_000);
    assert_eq!(chain.frames().len(), n_links);
    let mut rng = Rng::new(3);
    let q: Vec<f64> = (0..11_000).map(|_| rng.uniform(-0.01, 0.01)).collect();
    let t1 = Instant::now();
    let (tool, frames) = eval(&chain, &q, &[0, 5_000, n_links - 1]);
    let eval_time = t1.elapsed();
    println!(
        "10 MB URDF: {} bytes, load {:.2} s, evaluate (tool + 3 frames) {:.2} ms",
        text.len(),
        load_time.as_secs_f64(),
        eval_time.as_secs_f64() * 1e3
    );
    assert!(text.len() > 10_000_000, "{}", text.len());
    assert!(tool.pose.iter().chain(&tool.jac).all(|x| x.is_finite()));
    assert_eq!(frames[2].pose, tool.pose);
    // A few columns against central differences.
    let h = 1e-6;
    for col in [0, 4_999, 10_999] {
        let (mut qp, mut qm) = (q.clone(), q.clone());
        qp[col] += h;
        qm[col] -= h;
        let fd = fd_twist(
            &eval(&chain, &qp, &[]).0,
            &eval(&chain, &qm, &[]).0,
            2.0 * h,
        );
        for row in 0..6 {
            let e = (fd[row] - tool.j(row, col)).abs();
            assert!(e < 1e-6, "column {col} row {row}: {e}");
        }
    }
}

#[test]
fn not_xml_is_a_parse_error() {
    let path = temp_path("garbage.urdf");
    std::fs::write(&path, "this is { not xml ]] at all <<<").unwrap();
    let e = UrdfChain::load(&path, "a", "b", None).unwrap_err();
    let _ = std::fs::remove_file(&path);
    assert!(
        matches!(&e, UrdfError::Parse { file, .. } if file.contains("garbage.urdf")),
        "{e:?}"
    );
    assert!(e.to_string().contains("garbage.urdf"));
    // Not UTF-8, and XML that is no URDF.
    let e = UrdfChain::from_str("<html><body/></html>", "page.html", "a", "b", None).unwrap_err();
    assert!(
        matches!(&e, UrdfError::Parse { message, .. } if message.contains("<html>")),
        "{e:?}"
    );
    // ... while a prolog before <robot> is fine.
    let prolog =
        "\u{feff}<?xml version=\"1.0\"?>\n<!-- c -->\n<!DOCTYPE robot [ <!ENTITY x \"y\"> ]>\n\
        <robot name=\"r\"><link name=\"a\"/></robot>";
    assert!(UrdfChain::from_str(prolog, "p", "a", "a", None).is_ok());
    let path = temp_path("binary.urdf");
    std::fs::write(&path, [0xffu8, 0xfe, 0x00, 0x41]).unwrap();
    let e = UrdfChain::load(&path, "a", "b", None).unwrap_err();
    let _ = std::fs::remove_file(&path);
    assert!(matches!(e, UrdfError::Parse { .. }), "{e:?}");
}

#[test]
fn missing_file_is_an_io_error() {
    let path = temp_path("does-not-exist.urdf");
    let e = UrdfChain::load(&path, "a", "b", None).unwrap_err();
    assert!(
        matches!(&e, UrdfError::Io { path: p, kind, .. }
        if p.contains("does-not-exist.urdf") && *kind == std::io::ErrorKind::NotFound),
        "{e:?}"
    );
    assert!(e.to_string().contains("does-not-exist.urdf"));
}

#[test]
fn oversized_file_is_refused_before_reading() {
    // A sparse 65 MiB file: refused on its size, without reading it.
    let path = temp_path("huge.urdf");
    let f = std::fs::File::create(&path).unwrap();
    f.set_len(65 << 20).unwrap();
    drop(f);
    let t0 = Instant::now();
    let e = UrdfChain::load(&path, "a", "b", None).unwrap_err();
    let dt = t0.elapsed();
    let _ = std::fs::remove_file(&path);
    assert!(
        matches!(e, UrdfError::TooLarge { size, max, .. } if size == 65 << 20 && max == 64 << 20),
        "{e:?}"
    );
    assert!(dt.as_millis() < 500, "{dt:?}");
    assert!(e.to_string().contains("64 MiB"));
}
