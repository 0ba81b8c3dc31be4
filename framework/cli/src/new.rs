//! `fulcrum new KIND NAME [--path DIR]`: writes a plugin crate that builds out of tree
//! against this checkout's plugin API, with a test, named by the discovery scheme
//! (`fulcrum-KIND-NAME` → `libfulcrum_KIND_NAME.so`) so that `fulcrum plugins --path` finds
//! it after `cargo build`.

use std::path::{Path, PathBuf};

/// The plugin API of the checkout this binary was built from.
const API_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../plugin-api");

/// The kinds `new` can write.
pub const KINDS: [&str; 4] = ["task", "robot", "backend", "source"];

/// `snake_name` as a Rust type name.
fn camel(name: &str) -> String {
    name.split('_')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let mut c = p.chars();
            c.next()
                .map(|f| f.to_uppercase().chain(c).collect::<String>())
                .unwrap_or_default()
        })
        .collect()
}

fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.chars().next().is_some_and(|c| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "plugin name `{name}`: lower-case letters, digits and `_`, starting with a letter \
             (it is the name scenes use, `plugin = \"{name}\"`)"
        ))
    }
}

/// Writes the crate `dir/name`; returns its folder.
pub fn new_plugin(
    kind: &str,
    name: &str,
    dir: &Path,
    api: Option<&Path>,
) -> Result<PathBuf, String> {
    if !KINDS.contains(&kind) {
        return Err(format!("kind `{kind}`: one of {}", KINDS.join(", ")));
    }
    check_name(name)?;
    let api = match api {
        Some(a) => a.to_path_buf(),
        None => PathBuf::from(API_DIR),
    };
    let api = std::fs::canonicalize(&api).map_err(|e| {
        format!(
            "the plugin API is not at {} ({e}); give the Fulcrum checkout's \
             framework/plugin-api with --api DIR",
            api.display()
        )
    })?;
    let root = dir.join(name);
    if root.exists() {
        return Err(format!(
            "{} exists already; choose another NAME or --path",
            root.display()
        ));
    }
    let package = format!("fulcrum-{kind}-{}", name.replace('_', "-"));
    let ty = camel(name);
    let manifest = format!(
        r#"# A Fulcrum {kind} plugin, written by `fulcrum new {kind} {name}`. Build it with
# `cargo build` (or --release); the library, target/debug/libfulcrum_{kind}_{name}.so, follows
# the discovery scheme, so `fulcrum plugins --path target/debug` lists it and a scene whose
# plugin path holds that folder says `plugin = "{name}"` (or names the file itself).
[package]
name = "{package}"
version = "0.1.0"
edition = "2021"
publish = false

[lib]
crate-type = ["cdylib", "rlib"]

[dependencies]
fulcrum-plugin-api = {{ path = "{api}" }}

# Built on its own, not as part of another workspace.
[workspace]
"#,
        api = api.display().to_string().replace('\\', "/"),
    );
    let code = match kind {
        "task" => task_code(name, &ty),
        "robot" => robot_code(name, &ty),
        "source" => source_code(name, &ty),
        _ => backend_code(name, &ty),
    };
    let mk = |p: &Path| std::fs::create_dir_all(p).map_err(|e| format!("{}: {e}", p.display()));
    mk(&root.join("src"))?;
    let write = |p: PathBuf, text: &str| {
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    write(root.join("Cargo.toml"), &manifest)?;
    write(root.join("src/lib.rs"), &code)?;
    write(root.join(".gitignore"), "/target\nCargo.lock\n")?;
    Ok(root)
}

fn task_code(name: &str, ty: &str) -> String {
    format!(
        r#"//! `{name}`: a constraint plugin for Fulcrum. It keeps a frame's origin at or above a
//! height (world z), one inequality row per tick; change the rows to your constraint.
//! docs/writing-a-constraint-plugin.md in the Fulcrum repository walks through one.

use fulcrum_plugin_api::prelude::*;

/// keeps a frame's origin at or above a height (world z)
#[plugin(task, name = "{name}")]
pub struct {ty} {{
    /// the frame kept above the floor
    #[param(default = "gripper")]
    frame: Frame,
    /// height of the floor, world z
    #[param(unit = "m", default = 0.0)]
    height: f64,
}}

/// The row's right-hand side: `z + J_vz ṡ ΔT ≥ height` is `J_vz ṡ ≥ (height − z)/ΔT`.
fn floor_bound(z: f64, height: f64, dt: f64) -> f64 {{
    (height - z) / dt
}}

impl Task for {ty} {{
    fn setup(&mut self, _chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {{
        Ok(TaskShape::inequalities(1).with_outputs(&["height_above_floor"]))
    }}

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {{
        let z = tick.position(self.frame)[2];
        let j = tick.jacobian(self.frame);
        rows.g.set_row_with(0, |c| j.linear(c)[2]);
        rows.h[0] = floor_bound(z, self.height, tick.dt());
        rows.outputs[0] = z - self.height;
        Ok(())
    }}
}}

#[cfg(test)]
mod tests {{
    use super::*;

    #[test]
    fn on_the_floor_it_may_not_go_down_and_above_it_may_come_closer() {{
        assert_eq!(floor_bound(0.1, 0.1, 0.01), 0.0);
        // 5 mm above, 10 ms ticks: down at most 0.5 m/s.
        assert!((floor_bound(0.105, 0.1, 0.01) + 0.5).abs() < 1e-12);
    }}

    #[test]
    fn declares_its_name_and_parameters() {{
        assert_eq!({ty}::NAME, "{name}");
        assert_eq!({ty}::PARAMS.len(), 2);
    }}
}}
"#
    )
}

fn robot_code(name: &str, ty: &str) -> String {
    format!(
        r#"//! `{name}`: a robot plugin for Fulcrum. A one-joint linear stage along a fixed axis;
//! change the joints and the kinematics to your robot's.

use fulcrum_plugin_api::prelude::*;

/// one-joint linear stage along a fixed axis
#[plugin(robot, name = "{name}", init = joint)]
pub struct {ty} {{
    /// direction of travel in the base frame (normalized)
    #[param(default = [0.0, 0.0, 1.0])]
    axis: Direction,
    /// half stroke: the joint's limits are ±travel
    #[param(unit = "m", default = 0.02, positive)]
    travel: f64,
    #[state]
    joints: Vec<Coord>,
}}

impl {ty} {{
    fn joint(&mut self) -> Result<(), PluginError> {{
        self.joints = vec![Coord::new("s", Motion::Linear)
            .limits(-self.travel, self.travel)
            .max_speed(0.01)];
        Ok(())
    }}
}}

impl Robot for {ty} {{
    fn joints(&self) -> &[Coord] {{
        &self.joints
    }}
    fn actuators(&self) -> &[Coord] {{
        &self.joints
    }}
    fn evaluate(&self, q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError> {{
        let mut pose = Pose::IDENTITY;
        pose.translation = scale(&self.axis, q[0]);
        out.set_pose(&pose);
        // Twist [v; ω] of the tool in the base frame per unit joint rate.
        for (r, v) in self.axis.iter().enumerate() {{
            out.jacobian.set(r, 0, *v);
        }}
        out.actuators[0] = q[0];
        out.actuator_jacobian.set(0, 0, 1.0);
        Ok(())
    }}
}}

#[cfg(test)]
mod tests {{
    use super::*;

    #[test]
    fn declares_its_name_and_parameters() {{
        assert_eq!({ty}::NAME, "{name}");
        assert_eq!({ty}::PARAMS.len(), 2);
    }}

    /// The Jacobian (and those of any frame it publishes) against central differences
    /// of the poses, at 20 random states within the joints' limits: relative error at
    /// most 1e-6 (the differences themselves err by about 1e-10). Keep this test when
    /// you change the kinematics: it is what catches a wrong column.
    #[test]
    fn its_jacobian_matches_finite_differences() {{
        let mut robot = {ty} {{
            axis: Direction([0.6, 0.0, 0.8]),
            travel: 0.02,
            joints: Vec::new(),
        }};
        robot.joint().unwrap();
        let worst = fulcrum_plugin_api::check::worst_error(&robot, 20, 1).unwrap();
        assert!(worst <= 1e-6, "worst relative error {{worst:e}}");
    }}
}}
"#
    )
}

fn backend_code(name: &str, ty: &str) -> String {
    format!(
        r#"//! `{name}`: a backend plugin for Fulcrum. An ideal position backend (every joint is
//! where it was last commanded); replace `read` and `write` with your hardware's.

use fulcrum_plugin_api::prelude::*;

/// ideal joints: measured = commanded
#[plugin(backend, name = "{name}")]
pub struct {ty} {{
    /// Last commanded position per channel, SI.
    #[state]
    position: Vec<f64>,
    #[state]
    active: bool,
}}

impl Backend for {ty} {{
    fn configure(&mut self, chain: &ChainView<'_>) -> Result<BackendShape, PluginError> {{
        self.position = (0..chain.dof()).map(|i| chain.start(i)).collect();
        Ok(BackendShape {{
            space: Space::Joint,
            command_mode: CommandMode::Position,
            channels: chain.dof(),
            // A simulation: the run may use the virtual clock. Say true for real motors.
            hardware: false,
        }})
    }}
    fn activate(&mut self) -> Result<(), PluginError> {{
        self.active = true;
        Ok(())
    }}
    fn deactivate(&mut self) -> Result<(), PluginError> {{
        self.active = false;
        Ok(())
    }}
    fn read(&mut self, _t: f64, _dt: f64, out: &mut Measurement<'_>) -> Result<(), PluginError> {{
        out.position.copy_from_slice(&self.position);
        out.velocity.fill(0.0);
        Ok(())
    }}
    fn write(&mut self, _t: f64, _dt: f64, command: &[f64]) -> Result<(), PluginError> {{
        if !self.active {{
            return Err(PluginError::new("written before activate"));
        }}
        self.position.copy_from_slice(command);
        Ok(())
    }}
}}

#[cfg(test)]
mod tests {{
    use super::*;

    #[test]
    fn declares_its_name_and_no_parameters() {{
        assert_eq!({ty}::NAME, "{name}");
        assert!({ty}::PARAMS.is_empty());
    }}
}}
"#
    )
}

fn source_code(name: &str, ty: &str) -> String {
    format!(
        r#"//! `{name}`: an operator input source plugin for Fulcrum, for a scene's
//! `[input] source = "{name}"`. It sends a constant twist at `rate` (a sampled master);
//! replace `poll` with your device's reading. `poll` runs in the optimizer loop once per
//! tick and must not block; the runtime checks every command (NaN refused, silence past
//! the scene's `[input] timeout` holds, clutch and deadman hold).

use fulcrum_plugin_api::prelude::*;

/// a constant twist, sent at a fixed rate
#[plugin(source, name = "{name}")]
pub struct {ty} {{
    /// linear velocity, world frame
    #[param(unit = "m/s", default = [0.001, 0.0, 0.0])]
    linear: [f64; 3],
    /// how often a command is sent
    #[param(unit = "1/s", default = 50.0, positive)]
    rate: f64,
    /// when the next command is due, s
    #[state]
    next: f64,
}}

impl Source for {ty} {{
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, PluginError> {{
        if t + 1e-9 < self.next {{
            return Ok(None);
        }}
        self.next = t + 1.0 / self.rate;
        let l = self.linear;
        Ok(Some(OperatorCommand::world([l[0], l[1], l[2], 0.0, 0.0, 0.0])))
    }}
}}

#[cfg(test)]
mod tests {{
    use super::*;

    #[test]
    fn sends_at_its_rate() {{
        let mut s = {ty} {{ linear: [0.001, 0.0, 0.0], rate: 50.0, next: 0.0 }};
        assert!(s.poll(0.0).unwrap().is_some());
        assert!(s.poll(0.01).unwrap().is_none(), "20 ms between commands");
        assert_eq!(s.poll(0.02).unwrap().unwrap().twist[0], 0.001);
        assert_eq!({ty}::NAME, "{name}");
    }}
}}
"#
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_types_and_bad_names_are_refused() {
        assert_eq!(camel("my_fixture"), "MyFixture");
        assert_eq!(camel("x2_y"), "X2Y");
        assert!(check_name("My-Fixture").is_err());
        assert!(check_name("2d").is_err());
        assert!(check_name("plane_2").is_ok());
    }
}
