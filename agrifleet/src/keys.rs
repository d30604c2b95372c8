//! Fleet keys: `agrifleet keys init` makes a fleet CA and one identity per process
//! (`coordinator`, `uav-<id>`, `replay`, `observer`), each a certificate the CA
//! signed with the identity as its common name, plus a ready zenoh configuration per
//! process; `--keys DIR` makes a process use its identity for mutual TLS, so a
//! process without a certificate of the fleet's CA cannot connect.
//!
//! The folder:
//!
//! | file | what |
//! |---|---|
//! | `fleet.toml` | the fleet id, UAV count and host names the keys were made for |
//! | `ca.crt`, `ca.key` | the fleet CA (keep `ca.key` on the ground station, or offline) |
//! | `<identity>.crt`, `<identity>.key` | one process's certificate and private key |
//! | `zenoh/<identity>.json5` | its zenoh configuration (mTLS on, QUIC links only) |
//! | `fleet.key` | the fleet's message key (hex): every message is sealed with it |

use crate::cli::KeysInitArgs;
use anyhow::{Context, Result, bail};
use protocol::auth::FleetKey;
use protocol::transport::zenoh::ZenohTls;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The identity of the coordinator.
pub const COORDINATOR: &str = "coordinator";
/// The identity of `agrifleet replay`.
pub const REPLAY: &str = "replay";
/// The identity of read-only tools (the progress bar of `up`).
pub const OBSERVER: &str = "observer";

/// The fleet's message key in a keys folder ([`protocol::auth`]).
pub const FLEET_KEY: &str = "fleet.key";

/// A fresh fleet key from the thread's generator (ChaCha seeded by the OS).
fn new_fleet_key() -> FleetKey {
    use rand::RngExt;
    let mut bytes = [0u8; protocol::auth::KEY_BYTES];
    rand::rng().fill(&mut bytes[..]);
    FleetKey::from_bytes(bytes)
}

/// The fleet's message key from the keys folder `dir`.
pub fn fleet_key(dir: &Path) -> Result<FleetKey> {
    FleetKey::load(&dir.join(FLEET_KEY)).with_context(|| {
        format!(
            "{} holds no fleet message key: make the folder again with `agrifleet keys init`",
            dir.display()
        )
    })
}

/// The identity of UAV `id`'s agent.
pub fn uav(id: u32) -> String {
    format!("uav-{id}")
}

/// What `fleet.toml` says about a keys folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeysManifest {
    /// The fleet id the keys are for.
    pub fleet: String,
    /// UAV identities made: `uav-0` to `uav-<uavs - 1>`.
    pub uavs: u32,
    /// Host names and addresses the certificates are valid for (what `--connect`
    /// dials).
    pub hosts: Vec<String>,
}

fn write_file(path: &Path, text: &str, secret: bool) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    if secret {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
            .with_context(|| format!("cannot restrict {}", path.display()))?;
    }
    Ok(())
}

/// Makes the fleet CA and every identity in `out`; returns the manifest.
pub fn init(fleet: &str, uavs: u32, hosts: &[String], out: &Path) -> Result<KeysManifest> {
    if fleet.is_empty() {
        bail!("--fleet must name the fleet the keys are for");
    }
    if hosts.is_empty() {
        bail!("--host must name at least one host the ground station is dialled by");
    }
    std::fs::create_dir_all(out.join("zenoh"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    let out = out
        .canonicalize()
        .with_context(|| format!("cannot resolve {}", out.display()))?;
    let ca_key = KeyPair::generate().context("cannot make the CA key")?;
    let mut ca = CertificateParams::new(Vec::<String>::new()).context("CA parameters")?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    ca.distinguished_name
        .push(DnType::CommonName, format!("agrifleet fleet {fleet} CA"));
    ca.distinguished_name
        .push(DnType::OrganizationName, format!("agrifleet fleet {fleet}"));
    let ca_cert = ca.self_signed(&ca_key).context("cannot sign the CA")?;
    write_file(&out.join("ca.crt"), &ca_cert.pem(), false)?;
    write_file(&out.join("ca.key"), &ca_key.serialize_pem(), true)?;
    let issuer = Issuer::new(ca, ca_key);

    let mut identities = vec![
        COORDINATOR.to_string(),
        REPLAY.to_string(),
        OBSERVER.to_string(),
    ];
    identities.extend((0..uavs).map(uav));
    for name in &identities {
        let key = KeyPair::generate().with_context(|| format!("cannot make {name}'s key"))?;
        // Every identity may listen (a peer), so each names the hosts it may be
        // dialled by; the common name is the identity.
        let mut p = CertificateParams::new(hosts.to_vec())
            .with_context(|| format!("{name}: host names {hosts:?}"))?;
        p.distinguished_name.push(DnType::CommonName, name.clone());
        p.distinguished_name
            .push(DnType::OrganizationName, format!("agrifleet fleet {fleet}"));
        p.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = p
            .signed_by(&key, &issuer)
            .with_context(|| format!("cannot sign {name}'s certificate"))?;
        write_file(&out.join(format!("{name}.crt")), &cert.pem(), false)?;
        write_file(&out.join(format!("{name}.key")), &key.serialize_pem(), true)?;
        let files = identity_files(&out, name);
        let acl = (name == COORDINATOR).then(|| access_control(fleet, uavs));
        write_file(
            &out.join("zenoh").join(format!("{name}.json5")),
            &zenoh_config(&files, acl)?,
            false,
        )?;
    }
    write_file(&out.join(FLEET_KEY), &new_fleet_key().to_hex(), true)?;
    let manifest = KeysManifest {
        fleet: fleet.to_string(),
        uavs,
        hosts: hosts.to_vec(),
    };
    write_file(
        &out.join("fleet.toml"),
        &toml::to_string(&manifest).context("the manifest")?,
        false,
    )?;
    Ok(manifest)
}

fn identity_files(dir: &Path, name: &str) -> ZenohTls {
    ZenohTls {
        root_ca: dir.join("ca.crt"),
        certificate: dir.join(format!("{name}.crt")),
        private_key: dir.join(format!("{name}.key")),
    }
}

/// The coordinator's access control, enforced by its router on every link by the
/// peer certificate's common name: `uav-<id>` may publish only its own hello,
/// telemetry, obstacle, applied and planning topics and its own liveliness token;
/// `observer` only reads; `replay` (the operator's tool) may publish anything. Every
/// identity reads the fleet's topics, and only the coordinator itself (the router's
/// own session) publishes plans, clock, status, field, coverage and scenario.
/// Anything else is denied.
pub fn access_control(fleet: &str, uavs: u32) -> serde_json::Value {
    let all = format!("agrifleet/{fleet}/**");
    let mut rules = vec![
        serde_json::json!({
            "id": "read",
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [all],
        }),
        serde_json::json!({
            "id": "deliver",
            "messages": ["put", "delete", "declare_subscriber", "liveliness_token",
                         "declare_liveliness_subscriber", "liveliness_query", "query", "reply",
                         "declare_queryable"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [all],
        }),
        serde_json::json!({
            "id": "replay",
            "messages": ["put", "delete", "liveliness_token"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": ["agrifleet/**"],
        }),
    ];
    let mut subjects = vec![
        serde_json::json!({ "id": OBSERVER, "cert_common_names": [OBSERVER] }),
        serde_json::json!({ "id": REPLAY, "cert_common_names": [REPLAY] }),
    ];
    let mut policies = vec![
        serde_json::json!({ "rules": ["read", "deliver"], "subjects": [OBSERVER] }),
        serde_json::json!({ "rules": ["read", "deliver", "replay"], "subjects": [REPLAY] }),
    ];
    for id in 0..uavs {
        let me = uav(id);
        let own: Vec<String> = ["hello", "telemetry", "obstacle", "applied", "planning"]
            .iter()
            .map(|t| format!("agrifleet/{fleet}/{t}/{me}"))
            .collect();
        rules.push(serde_json::json!({
            "id": format!("{me}-publishes"),
            "messages": ["put", "delete"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": own,
        }));
        rules.push(serde_json::json!({
            "id": format!("{me}-alive"),
            "messages": ["liveliness_token"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [format!("agrifleet/{fleet}/alive/{me}")],
        }));
        subjects.push(serde_json::json!({ "id": me, "cert_common_names": [me] }));
        policies.push(serde_json::json!({
            "rules": ["read", "deliver", format!("{me}-publishes"), format!("{me}-alive")],
            "subjects": [me],
        }));
    }
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// A zenoh JSON5 configuration (JSON is JSON5) with one identity's mutual TLS, on
/// QUIC links only (see `ZenohOptions::tls` for why not `tls/`), and the fleet's
/// access control for the coordinator's router.
fn zenoh_config(files: &ZenohTls, acl: Option<serde_json::Value>) -> Result<String> {
    let path = |p: &Path| p.display().to_string();
    let mut config = serde_json::json!({
        "transport": { "link": {
            "protocols": ["quic"],
            "tls": {
                "root_ca_certificate": path(&files.root_ca),
                "listen_certificate": path(&files.certificate),
                "listen_private_key": path(&files.private_key),
                "connect_certificate": path(&files.certificate),
                "connect_private_key": path(&files.private_key),
                "enable_mtls": true,
                "verify_name_on_connect": true,
                "close_link_on_expiration": true,
            },
        }},
    });
    if let Some(acl) = acl {
        config["access_control"] = acl;
    }
    Ok(serde_json::to_string_pretty(&config)?)
}

/// The zenoh configuration file `keys init` wrote for `identity`, if any.
pub fn zenoh_config_file(dir: &Path, identity: &str) -> Option<PathBuf> {
    let p = dir.join("zenoh").join(format!("{identity}.json5"));
    p.is_file().then_some(p)
}

/// The TLS files of `identity` in the keys folder `dir`, after checking the folder
/// is one `keys init` made for `fleet` and holds that identity.
pub fn load(dir: &Path, fleet: &str, identity: &str) -> Result<ZenohTls> {
    let manifest_path = dir.join("fleet.toml");
    let text = std::fs::read_to_string(&manifest_path).with_context(|| {
        format!(
            "{} is not a keys folder (no fleet.toml): make one with `agrifleet keys init`",
            dir.display()
        )
    })?;
    let manifest: KeysManifest =
        toml::from_str(&text).with_context(|| format!("{}", manifest_path.display()))?;
    if manifest.fleet != fleet {
        bail!(
            "the keys in {} are for fleet {:?}, this process is in fleet {fleet:?}",
            dir.display(),
            manifest.fleet
        );
    }
    let dir = dir
        .canonicalize()
        .with_context(|| format!("cannot resolve {}", dir.display()))?;
    let files = identity_files(&dir, identity);
    for f in [&files.root_ca, &files.certificate, &files.private_key] {
        if !f.is_file() {
            bail!(
                "{} has no {} (identities: coordinator, replay, observer, uav-0 to uav-{})",
                dir.display(),
                f.file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
                manifest.uavs.saturating_sub(1)
            );
        }
    }
    Ok(files)
}

/// Runs `agrifleet keys init`.
pub fn run_init(args: &KeysInitArgs) -> Result<ExitCode> {
    let m = init(&args.fleet, args.uavs, &args.host, &args.out)?;
    println!(
        "fleet {} keys in {}: CA, coordinator, replay, observer and uav-0 to uav-{} \
         (valid for {}); zenoh configurations in {}",
        m.fleet,
        args.out.display(),
        m.uavs.saturating_sub(1),
        m.hosts.join(", "),
        args.out.join("zenoh").display()
    );
    println!(
        "copy ca.crt and uav-<id>.crt/.key to each drone; keep ca.key off the bus \
         (it signs new identities)"
    );
    Ok(ExitCode::SUCCESS)
}

/// A fresh keys folder for `up --secure` under `dir`.
pub fn fresh(dir: &Path, fleet: &str, uavs: u32) -> Result<PathBuf> {
    let out = dir.join("keys");
    if out.exists() {
        std::fs::remove_dir_all(&out)
            .with_context(|| format!("cannot clear the old keys in {}", out.display()))?;
    }
    init(fleet, uavs, &["127.0.0.1".into(), "localhost".into()], &out)?;
    Ok(out)
}
