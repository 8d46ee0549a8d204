//! `aim bench fuzz`: the wire decoders (`aim_proto::fuzz`) and every config
//! parser, fed mutated inputs; counts inputs, rejections and panics per
//! target. Config inputs start from the documented files in `deploy/` and get
//! byte edits or a value replaced by an edge literal (NaN, negative, huge,
//! wrong type, empty).

use std::time::Instant;

use aim_proto::fuzz::FuzzReport;
use rand::{Rng, SeedableRng};

/// Config parsers, each with the documented file it mutates.
const CONFIGS: [(&str, &str); 9] = [
    ("planner.toml", include_str!("../../deploy/planner.toml")),
    ("sim.toml", include_str!("../../deploy/sim.toml")),
    ("agent.toml", include_str!("../../deploy/agent.toml")),
    ("agent-ros2.toml", include_str!("../../deploy/agent-ros2.toml")),
    ("sim-ros2.toml", include_str!("../../deploy/sim-ros2.toml")),
    ("secure/planner.toml", include_str!("../../deploy/secure/planner.toml")),
    ("transport/zenoh-peer.toml", include_str!("../../deploy/transport/zenoh-peer.toml")),
    ("secure/usrpwd/router.toml", include_str!("../../deploy/secure/usrpwd/router.toml")),
    ("fleet.toml (aim certs)", "fleet = \"fleet\"\nplanner = \"planner\"\nsimulators = [\"sim\"]\noperators = [\"operator\"]\nrouters = [\"router\"]\n\n[robots]\nrobot0 = \"robot0\"\nrobot1 = \"sim\"\n"),
];

/// Parses `text` the way the process that reads `name` does; `Ok` when it is
/// accepted.
fn parse(name: &str, text: &str) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    match name {
        "planner.toml" | "secure/planner.toml" => {
            toml::from_str::<aim_server::PlannerProcessConfig>(text)
                .map(drop)
                .map_err(|x| e(&x))
        }
        "sim.toml" => toml::from_str::<aim_sim_bridge::SimProcessConfig>(text)
            .map_err(|x| e(&x))
            .and_then(|c| c.world.load().map(drop).map_err(|x| e(&x))),
        "agent.toml" => {
            let cfg: aim_agent::AgentProcessConfig = toml::from_str(text).map_err(|x| e(&x))?;
            cfg.backend
                .settings::<aim_sim_bridge::SimBackendConfig>()
                .map(drop)
                .map_err(|x| e(&x))
        }
        "agent-ros2.toml" => {
            let cfg: aim_agent::AgentProcessConfig = toml::from_str(text).map_err(|x| e(&x))?;
            cfg.fleet_from_robot.validate()?;
            cfg.backend
                .settings::<aim_ros2_bridge::Ros2BackendConfig>()
                .and_then(|r| r.resolve(&cfg.robot).map(drop))
        }
        "sim-ros2.toml" => toml::from_str::<aim_sim_bridge::SimProcessConfig>(text)
            .map_err(|x| e(&x))
            .and_then(|c| c.world.load().map(drop).map_err(|x| e(&x))),
        "transport/zenoh-peer.toml" | "secure/usrpwd/router.toml" => {
            let t: toml::Table = toml::from_str(text).map_err(|x| e(&x))?;
            let section = t.get("transport").cloned().ok_or("no [transport]")?;
            section
                .try_into::<aim_transport::TransportConfig>()
                .map(drop)
                .map_err(|x| e(&x))
        }
        _ => toml::from_str::<crate::certs::FleetDescription>(text)
            .map_err(|x| e(&x))
            .and_then(|d| d.zenoh_acl().map(drop).map_err(|x| e(&x))),
    }
}

const EDGE_VALUES: [&str; 12] = [
    "nan",
    "-1",
    "-inf",
    "1e999",
    "0",
    "18446744073709551616",
    "\"\"",
    "[]",
    "{}",
    "true",
    "\"../../../etc/passwd\"",
    "\"x\"",
];

fn config_input(base: &str, rng: &mut rand_chacha::ChaCha8Rng) -> String {
    if rng.random_bool(0.5) {
        // Replace one value with an edge literal.
        let lines: Vec<&str> = base.lines().collect();
        let candidates: Vec<usize> = (0..lines.len())
            .filter(|&i| lines[i].contains(" = ") && !lines[i].trim_start().starts_with('#'))
            .collect();
        if let Some(&i) = candidates.get(rng.random_range(0..candidates.len().max(1))) {
            let (key, _) = lines[i].split_once(" = ").unwrap_or((lines[i], ""));
            let edge = EDGE_VALUES[rng.random_range(0..EDGE_VALUES.len())];
            let mut out: Vec<String> = lines.iter().map(|l| (*l).to_owned()).collect();
            out[i] = format!("{key} = {edge}");
            return out.join("\n");
        }
    }
    let bytes = aim_proto::fuzz::mutate(base.as_bytes().to_vec(), rng);
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Runs `inputs` inputs against config parser `name`.
pub fn run_config(name: &'static str, base: &str, seed: u64, inputs: u64) -> FuzzReport {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut r = FuzzReport {
        target: name,
        ..FuzzReport::default()
    };
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for _ in 0..inputs {
        let text = config_input(base, &mut rng);
        r.inputs += 1;
        match std::panic::catch_unwind(|| parse(name, &text)) {
            Ok(Ok(())) => r.accepted += 1,
            Ok(Err(_)) => r.rejected += 1,
            Err(_) => {
                r.panics += 1;
                r.first_panic.get_or_insert_with(|| text.into_bytes());
            }
        }
    }
    std::panic::set_hook(hook);
    r
}

/// Every target: (report, seconds).
pub fn run_all(seed: u64, wire_inputs: u64, config_inputs: u64) -> Vec<(FuzzReport, f64)> {
    let mut out = Vec::new();
    for target in aim_proto::fuzz::TARGETS {
        let t = Instant::now();
        let r = aim_proto::fuzz::run(target, seed, wire_inputs);
        out.push((r, t.elapsed().as_secs_f64()));
    }
    for (name, base) in CONFIGS {
        let t = Instant::now();
        let r = run_config(name, base, seed, config_inputs);
        out.push((r, t.elapsed().as_secs_f64()));
    }
    out
}

pub fn markdown(rows: &[(FuzzReport, f64)]) -> String {
    let mut s = String::from(
        "| target | inputs | accepted | rejected | panics | inputs/s |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for (r, secs) in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.0} |\n",
            r.target,
            r.inputs,
            r.accepted,
            r.rejected,
            r.panics,
            r.inputs as f64 / secs.max(1e-9)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_config_parsers_take_mutated_files_without_panicking() {
        for (name, base) in super::CONFIGS {
            assert!(super::parse(name, base).is_ok(), "{name} as shipped parses");
            let r = super::run_config(name, base, 3, 3_000);
            assert_eq!(
                r.panics,
                0,
                "{name} panicked on {:?}",
                r.first_panic.map(String::from_utf8)
            );
            assert!(r.rejected > 100, "{name}: the mutations are rejected too");
        }
    }
}
