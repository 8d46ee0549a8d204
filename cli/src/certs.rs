//! `aim certs`: a fleet's certificate authority, one certificate per
//! identity (planner, robot or simulator process, operator), and the Zenoh
//! access control generated from one fleet description.
//!
//! Identity is the certificate's common name (Zenoh reads it from the mutual
//! TLS handshake), or the same name as a Zenoh user with the password in
//! `<name>.password` (user/password authentication, checked by a router
//! against `passwords.txt`). The access control, deny by default, lets
//! - the planner alone publish `aim/<fleet>/planner/**` and its liveliness
//!   token;
//! - robot `r` (the certificate that speaks for it) alone publish
//!   `aim/<fleet>/agent/r/**` and the token `aim/<fleet>/alive/agent/r`;
//! - simulators publish `aim/<fleet>/sim/**`, operators
//!   `aim/<fleet>/control/**`, and operators alone may query the planner's
//!   control queryable `aim/<fleet>/planner/control` (which the planner
//!   alone may declare);
//! - every member subscribe to the fleet's keys;
//! - routers forward anything on the fleet's keys: a process behind a
//!   router sees the router's identity on everything it routes, so the
//!   router is trusted and enforces the rules above on what its clients send.
//!
//! Every process of the fleet loads the same file, so each enforces it on
//! what it receives: an agent takes goals only from the planner's identity,
//! also in peer mode.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aim_proto::keys::FleetKeys;
use aim_proto::RobotId;
use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};

/// The fleet description: who is who, by certificate common name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetDescription {
    pub fleet: String,
    /// The planner's common name.
    pub planner: String,
    /// Common names that may publish simulator keys (lockstep barriers).
    #[serde(default)]
    pub simulators: Vec<String>,
    /// Common names that may publish operator commands.
    #[serde(default)]
    pub operators: Vec<String>,
    /// Common names of the fleet's routers (trusted to forward).
    #[serde(default)]
    pub routers: Vec<String>,
    /// Robot id -> the common name that speaks for it (its own, or a
    /// simulator process hosting several robots).
    #[serde(default)]
    pub robots: BTreeMap<String, String>,
}

impl FleetDescription {
    fn keys(&self) -> anyhow::Result<FleetKeys> {
        Ok(FleetKeys::new(RobotId::new(self.fleet.clone())?))
    }

    /// Every common name of the fleet, once each.
    fn members(&self) -> Vec<String> {
        let mut all: Vec<String> = std::iter::once(self.planner.clone())
            .chain(self.simulators.iter().cloned())
            .chain(self.operators.iter().cloned())
            .chain(self.routers.iter().cloned())
            .chain(self.robots.values().cloned())
            .collect();
        all.sort();
        all.dedup();
        all
    }

    /// The Zenoh `access_control` object (JSON, which json5 reads).
    pub fn zenoh_acl(&self) -> anyhow::Result<serde_json::Value> {
        let keys = self.keys()?;
        for id in self.robots.keys() {
            RobotId::new(id.clone()).with_context(|| format!("robot id {id:?}"))?;
        }
        // Each identity is a certificate common name (mutual TLS) or the
        // same name as a Zenoh user (user/password): two ACL subjects.
        let subjects = |names: &mut dyn Iterator<Item = &String>| -> Vec<String> {
            names
                .flat_map(|n| [format!("cn:{n}"), format!("user:{n}")])
                .collect()
        };
        // What a sender may put, declare as a token, or answer a liveliness
        // query with, on its own keys.
        let publish = |id: &str, key_exprs: Vec<String>| {
            serde_json::json!({
                "id": id,
                "messages": ["put", "delete", "liveliness_token", "reply"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": key_exprs,
            })
        };
        let mut rules = vec![
            serde_json::json!({
                "id": "members-subscribe",
                "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
                "flows": ["ingress", "egress"],
                "permission": "allow",
                "key_exprs": [keys.fleet_all()],
            }),
            serde_json::json!({
                "id": "send-to-members",
                "messages": ["put", "delete", "liveliness_token", "reply", "declare_queryable", "query"],
                "flows": ["egress"],
                "permission": "allow",
                "key_exprs": [keys.fleet_all()],
            }),
            // The planner's control queryable, and operators' queries to it.
            serde_json::json!({
                "id": "planner-answers-control",
                "messages": ["declare_queryable"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": [keys.planner_control()],
            }),
            serde_json::json!({
                "id": "operators-command",
                "messages": ["query"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": [keys.planner_control()],
            }),
            serde_json::json!({
                "id": "routers-forward-queries",
                "messages": ["query", "declare_queryable"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": [keys.fleet_all()],
            }),
            publish(
                "planner-publishes",
                vec![keys.planner_all(), keys.alive_planner()],
            ),
            publish("simulators-publish", vec![keys.sim_all()]),
            publish("operators-publish", vec![keys.control_all()]),
            publish("routers-forward", vec![keys.fleet_all()]),
        ];
        let mut policies = vec![
            serde_json::json!({
                "rules": ["members-subscribe", "send-to-members"],
                "subjects": subjects(&mut self.members().iter()),
            }),
            serde_json::json!({"rules": ["planner-publishes", "planner-answers-control"], "subjects": subjects(&mut std::iter::once(&self.planner))}),
        ];
        if !self.simulators.is_empty() {
            policies.push(serde_json::json!({
                "rules": ["simulators-publish"],
                "subjects": subjects(&mut self.simulators.iter()),
            }));
        }
        for (rules, names) in [
            (
                &["operators-publish", "operators-command"][..],
                &self.operators,
            ),
            (
                &["routers-forward", "routers-forward-queries"][..],
                &self.routers,
            ),
        ] {
            if !names.is_empty() {
                policies.push(serde_json::json!({
                    "rules": rules,
                    "subjects": subjects(&mut names.iter()),
                }));
            }
        }
        for (robot, cn) in &self.robots {
            let id = RobotId::new(robot.clone())?;
            let rule = format!("robot-{robot}");
            rules.push(publish(
                &rule,
                vec![keys.agent_all(&id), keys.alive_agent(&id)],
            ));
            policies.push(serde_json::json!({"rules": [rule], "subjects": subjects(&mut std::iter::once(cn))}));
        }
        let subjects: Vec<_> = self
            .members()
            .iter()
            .flat_map(|n| {
                [
                    serde_json::json!({"id": format!("cn:{n}"), "cert_common_names": [n]}),
                    serde_json::json!({"id": format!("user:{n}"), "usernames": [n]}),
                ]
            })
            .collect();
        Ok(serde_json::json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        }))
    }
}

/// File names in a certificate folder.
pub struct CertFiles {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

pub fn files(dir: &Path, name: &str) -> CertFiles {
    CertFiles {
        ca: dir.join("ca.pem"),
        cert: dir.join(format!("{name}.pem")),
        key: dir.join(format!("{name}-key.pem")),
    }
}

fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("writing {}", path.display()))?;
    f.write_all(text.as_bytes())?;
    Ok(())
}

/// A fresh password: 32 random bytes from the OS, in hex.
fn new_password() -> anyhow::Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("reading /dev/urandom")?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// `<name>.password` in `dir`, made once (kept when the certificate is
/// issued again, so running clients keep working).
fn ensure_password(dir: &Path, name: &str) -> anyhow::Result<PathBuf> {
    let path = dir.join(format!("{name}.password"));
    if !path.exists() {
        write_private(&path, &format!("{}\n", new_password()?))?;
    }
    Ok(path)
}

/// Creates the fleet's certificate authority in `dir` (refuses to replace
/// one) and an empty fleet description.
pub fn init(dir: &Path, fleet: &str, planner: &str) -> anyhow::Result<()> {
    RobotId::new(fleet.to_owned()).with_context(|| format!("fleet name {fleet:?}"))?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let ca = dir.join("ca.pem");
    if ca.exists() {
        bail!(
            "{} exists: this folder already has a fleet CA",
            ca.display()
        );
    }
    let key = rcgen::KeyPair::generate()?;
    let mut params = rcgen::CertificateParams::new(Vec::<String>::new())?;
    params
        .distinguished_name
        .push(rcgen::DnType::CommonName, format!("aim fleet {fleet} CA"));
    params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    params.key_usages = vec![
        rcgen::KeyUsagePurpose::KeyCertSign,
        rcgen::KeyUsagePurpose::CrlSign,
        rcgen::KeyUsagePurpose::DigitalSignature,
    ];
    let cert = params.self_signed(&key)?;
    write_private(&dir.join("ca-key.pem"), &key.serialize_pem())?;
    std::fs::write(&ca, cert.pem())?;
    let description = FleetDescription {
        fleet: fleet.to_owned(),
        planner: planner.to_owned(),
        simulators: Vec::new(),
        operators: Vec::new(),
        routers: Vec::new(),
        robots: BTreeMap::new(),
    };
    save(dir, &description)
}

/// A certificate for identity `name` signed by the CA in `dir`, valid for
/// `hosts` (DNS names or IP addresses its peers connect to).
pub fn issue(dir: &Path, name: &str, hosts: &[String]) -> anyhow::Result<CertFiles> {
    RobotId::new(name.to_owned()).with_context(|| format!("identity {name:?}"))?;
    let ca_pem = std::fs::read_to_string(dir.join("ca.pem"))
        .with_context(|| format!("no fleet CA in {} (run `aim certs init`)", dir.display()))?;
    let ca_key = rcgen::KeyPair::from_pem(&std::fs::read_to_string(dir.join("ca-key.pem"))?)?;
    let issuer = rcgen::Issuer::from_ca_cert_pem(&ca_pem, ca_key)?;
    let mut params = rcgen::CertificateParams::new(hosts.to_vec())?;
    params
        .distinguished_name
        .push(rcgen::DnType::CommonName, name);
    params.key_usages = vec![
        rcgen::KeyUsagePurpose::DigitalSignature,
        rcgen::KeyUsagePurpose::KeyEncipherment,
    ];
    params.extended_key_usages = vec![
        rcgen::ExtendedKeyUsagePurpose::ServerAuth,
        rcgen::ExtendedKeyUsagePurpose::ClientAuth,
    ];
    let key = rcgen::KeyPair::generate()?;
    let cert = params.signed_by(&key, &issuer)?;
    let out = files(dir, name);
    std::fs::write(&out.cert, cert.pem())?;
    write_private(&out.key, &key.serialize_pem())?;
    ensure_password(dir, name)?;
    Ok(out)
}

pub fn load(dir: &Path) -> anyhow::Result<FleetDescription> {
    let path = dir.join("fleet.toml");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("{}", path.display()))
}

/// Writes the fleet description and the access control generated from it.
/// Each file is replaced atomically (written beside it, then renamed), so a
/// process starting meanwhile reads the old access control or the new one,
/// never a half-written file.
pub fn save(dir: &Path, d: &FleetDescription) -> anyhow::Result<()> {
    let replace = |name: &str, text: String| -> anyhow::Result<()> {
        let (tmp, path) = (dir.join(format!(".{name}.tmp")), dir.join(name));
        std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("replacing {}", path.display()))
    };
    replace("fleet.toml", toml::to_string(d)?)?;
    replace("acl.json5", serde_json::to_string_pretty(&d.zenoh_acl()?)?)?;
    // The routers' user/password dictionary: every member with a password.
    let mut dictionary = String::new();
    for name in d.members() {
        if let Ok(text) = std::fs::read_to_string(dir.join(format!("{name}.password"))) {
            dictionary.push_str(&format!("{name}:{}\n", text.trim()));
        }
    }
    let tmp = dir.join(".passwords.txt.tmp");
    write_private(&tmp, &dictionary)?;
    std::fs::rename(&tmp, dir.join("passwords.txt")).context("replacing passwords.txt")
}

#[derive(Args)]
pub struct CertsArgs {
    #[command(subcommand)]
    which: CertsCommand,
}

#[derive(Subcommand)]
enum CertsCommand {
    /// Create a fleet CA, the planner's certificate and fleet.toml + acl.json5 in --dir.
    Init {
        #[arg(long)]
        dir: PathBuf,
        #[arg(long, default_value = "fleet")]
        fleet: String,
        /// The planner's identity (certificate common name).
        #[arg(long, default_value = "planner")]
        planner: String,
        /// Addresses peers use to reach the planner (subject alternative names).
        #[arg(long = "host", default_values_t = [String::from("localhost"), String::from("127.0.0.1")])]
        hosts: Vec<String>,
    },
    /// A certificate for one robot (its id is its identity), or with --name for
    /// a process that speaks for several robots (a simulator).
    AddRobot {
        #[arg(long)]
        dir: PathBuf,
        /// Robot ids, comma-separated.
        #[arg(long, value_delimiter = ',', required = true)]
        robot: Vec<String>,
        /// The identity when it is not the (single) robot id.
        #[arg(long)]
        name: Option<String>,
        /// The identity may also publish simulator keys (lockstep barriers).
        #[arg(long)]
        simulator: bool,
        #[arg(long = "host", default_values_t = [String::from("localhost"), String::from("127.0.0.1")])]
        hosts: Vec<String>,
    },
    /// A certificate for a router of the fleet (`aim router`): trusted to forward
    /// what it routes, it enforces the access control on its clients.
    AddRouter {
        #[arg(long)]
        dir: PathBuf,
        #[arg(long, default_value = "router")]
        name: String,
        /// Addresses clients use to reach the router.
        #[arg(long = "host", default_values_t = [String::from("localhost"), String::from("127.0.0.1")])]
        hosts: Vec<String>,
    },
    /// A certificate for an operator (may publish operator commands, reads everything).
    AddOperator {
        #[arg(long)]
        dir: PathBuf,
        #[arg(long, default_value = "operator")]
        name: String,
        #[arg(long = "host", default_values_t = [String::from("localhost"), String::from("127.0.0.1")])]
        hosts: Vec<String>,
    },
}

/// Adds robots spoken for by `name` (and a simulator role) to the fleet in
/// `dir` and issues its certificate.
pub fn add_robots(
    dir: &Path,
    robots: &[String],
    name: &str,
    simulator: bool,
    hosts: &[String],
) -> anyhow::Result<CertFiles> {
    let mut d = load(dir)?;
    for r in robots {
        RobotId::new(r.clone()).with_context(|| format!("robot id {r:?}"))?;
        d.robots.insert(r.clone(), name.to_owned());
    }
    if simulator && !d.simulators.iter().any(|s| s == name) {
        d.simulators.push(name.to_owned());
    }
    let out = issue(dir, name, hosts)?;
    save(dir, &d)?;
    Ok(out)
}

/// Which list of the fleet description a new identity joins.
#[derive(Debug, Clone, Copy)]
pub enum Role {
    Operator,
    Router,
}

pub fn add_member(
    dir: &Path,
    role: Role,
    name: &str,
    hosts: &[String],
) -> anyhow::Result<CertFiles> {
    let mut d = load(dir)?;
    let list = match role {
        Role::Operator => &mut d.operators,
        Role::Router => &mut d.routers,
    };
    if !list.iter().any(|o| o == name) {
        list.push(name.to_owned());
    }
    let out = issue(dir, name, hosts)?;
    save(dir, &d)?;
    Ok(out)
}

pub fn run(args: CertsArgs) -> anyhow::Result<()> {
    let (dir, written) = match args.which {
        CertsCommand::Init {
            dir,
            fleet,
            planner,
            hosts,
        } => {
            init(&dir, &fleet, &planner)?;
            let f = issue(&dir, &planner, &hosts)?;
            // passwords.txt with the planner's password.
            save(&dir, &load(&dir)?)?;
            (dir, f)
        }
        CertsCommand::AddRobot {
            dir,
            robot,
            name,
            simulator,
            hosts,
        } => {
            let name = match (name, robot.as_slice()) {
                (Some(n), _) => n,
                (None, [one]) => one.clone(),
                (None, _) => bail!("several robots share one certificate: give it a --name"),
            };
            let f = add_robots(&dir, &robot, &name, simulator, &hosts)?;
            (dir, f)
        }
        CertsCommand::AddOperator { dir, name, hosts } => {
            let f = add_member(&dir, Role::Operator, &name, &hosts)?;
            (dir, f)
        }
        CertsCommand::AddRouter { dir, name, hosts } => {
            let f = add_member(&dir, Role::Router, &name, &hosts)?;
            (dir, f)
        }
    };
    println!(
        "wrote {} and {} (CA {}), its password in {}; fleet.toml, acl.json5 and passwords.txt in {} are up to date",
        written.cert.display(),
        written.key.display(),
        written.ca.display(),
        written.cert.with_extension("password").display(),
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;

    use super::*;

    #[test]
    fn every_identity_gets_a_private_password_and_a_user_subject() {
        let dir = tempfile::tempdir().expect("temp dir");
        let dir = dir.path();
        let hosts = ["localhost".to_owned()];
        init(dir, "f", "planner").expect("init");
        issue(dir, "planner", &hosts).expect("planner");
        add_robots(dir, &["r1".into()], "r1", false, &hosts).expect("r1");
        let dictionary = std::fs::read_to_string(dir.join("passwords.txt")).expect("dictionary");
        let lines: Vec<&str> = dictionary.lines().collect();
        assert_eq!(lines.len(), 2, "{dictionary}");
        for (line, name) in lines.iter().zip(["planner", "r1"]) {
            let password = std::fs::read_to_string(dir.join(format!("{name}.password")))
                .expect("password file");
            assert_eq!(*line, format!("{name}:{}", password.trim()));
            assert_eq!(password.trim().len(), 64, "32 random bytes in hex");
        }
        for f in ["passwords.txt", "planner.password", "r1.password"] {
            let mode = std::fs::metadata(dir.join(f))
                .expect("meta")
                .permissions()
                .mode();
            assert_eq!(mode & 0o077, 0, "{f} is private");
        }
        // Issuing again keeps the password (running clients keep working).
        let before = std::fs::read_to_string(dir.join("r1.password")).expect("read");
        issue(dir, "r1", &hosts).expect("again");
        assert_eq!(
            std::fs::read_to_string(dir.join("r1.password")).expect("read"),
            before
        );
        // The robot's rule names it by common name and by user name.
        let acl = load(dir).expect("fleet").zenoh_acl().expect("acl");
        let policy = acl["policies"]
            .as_array()
            .expect("policies")
            .iter()
            .find(|p| p["rules"][0] == "robot-r1")
            .expect("the robot's policy");
        assert_eq!(policy["subjects"], serde_json::json!(["cn:r1", "user:r1"]));
        let subjects = acl["subjects"].as_array().expect("subjects");
        assert!(subjects.contains(&serde_json::json!({"id": "user:r1", "usernames": ["r1"]})));
        assert!(subjects.contains(&serde_json::json!({"id": "cn:r1", "cert_common_names": ["r1"]})));
    }
}
