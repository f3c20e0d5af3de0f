//! Built-in configurations.
//!
//! `paper-waypoint` — the paper's 2D double integrator in waypoint tracking-error form
//! (Sections 4.3 and 5): `dt = 0.1`, state `[p1, v1, p2, v2]`, per axis `A = [[1, 0.1], [0, 1]]`,
//! `B = [0; 1]`, `C` picks the positions, `H = -C^T` (waypoint increments `w = r_{k+1} - r_k`),
//! `Q = I_4`, `R = I_2`, `eps_w = eps_e = 1`, L1 objective, `T = 200`, strictly proper
//! controller, no bound on `Phi_xe`.
//!
//! `paper-waypoint-robust` — the same plant with the robust program of Section 4.3 and the error
//! model `slope = 0.25, r0 = 0.05, radius = 1, delta_ref = 0.01, r_ref = 0.05`.

/// Names and TOML texts of the presets.
pub const PRESETS: &[(&str, &str)] = &[
    ("paper-waypoint", PAPER_WAYPOINT),
    ("paper-waypoint-robust", PAPER_WAYPOINT_ROBUST),
];

/// The plant and cost shared by the paper presets (a string literal, so presets can be
/// assembled with `concat!`).
macro_rules! paper_plant {
    () => {
        r#"[system]
a = [[1.0, 0.1, 0.0, 0.0],
     [0.0, 1.0, 0.0, 0.0],
     [0.0, 0.0, 1.0, 0.1],
     [0.0, 0.0, 0.0, 1.0]]
b = [[0.0, 0.0],
     [1.0, 0.0],
     [0.0, 0.0],
     [0.0, 1.0]]
c = [[1.0, 0.0, 0.0, 0.0],
     [0.0, 0.0, 1.0, 0.0]]
h = [[-1.0, 0.0],
     [0.0, 0.0],
     [0.0, -1.0],
     [0.0, 0.0]]

[cost]
q = [[1.0, 0.0, 0.0, 0.0],
     [0.0, 1.0, 0.0, 0.0],
     [0.0, 0.0, 1.0, 0.0],
     [0.0, 0.0, 0.0, 1.0]]
r = [[1.0, 0.0],
     [0.0, 1.0]]

"#
    };
}

/// The `paper-waypoint` preset.
pub const PAPER_WAYPOINT: &str = concat!(
    "# The paper's 2D double integrator (dt = 0.1) in waypoint tracking-error form.\n",
    paper_plant!(),
    r#"[noise]
eps_w = 1.0
eps_e = 1.0

[synthesis]
objective = "l1"
horizon = 200
feedthrough = false
"#
);

/// The `paper-waypoint-robust` preset.
pub const PAPER_WAYPOINT_ROBUST: &str = concat!(
    "# The paper's waypoint problem with the robust program of Section 4.3.\n",
    paper_plant!(),
    r#"[synthesis]
objective = "l1"
horizon = 200
feedthrough = false

[robust]
slope = 0.25
r0 = 0.05
radius = 1.0
delta_ref = 0.01
r_ref = 0.05
"#
);

/// The TOML text of a preset, or a usage error listing the names.
pub fn preset(name: &str) -> Result<&'static str, crate::CliError> {
    PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
            crate::CliError::Usage(format!(
                "unknown preset '{name}'; available: {}",
                names.join(", ")
            ))
        })
}
