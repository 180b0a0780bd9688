//! Keeping strangers out of the fleet: user/password authentication on every zenoh link, and
//! access control at the broker's router so that each member may do only its role's part.
//!
//! - Credentials: a dictionary file of `user:password` lines (zenoh's format). The router checks
//!   every client against it; a client gives its own line (`--user NAME --credentials FILE`).
//! - Members (`sgim broker --members FILE`, TOML): `learners`, `teachers` and `observers`, by user
//!   name. The broker turns them into zenoh's access control (default: deny):
//!   - a learner may publish only its own dataset (`sgim/datasets/NAME/records`), hear its own
//!     acknowledgements, and query the broker and the teachers' repertoires;
//!   - a teacher may hold tokens and serve queryables under `sgim/teachers/**` and reply there;
//!   - an observer may only query the broker's registry.
//!
//!   A learner therefore cannot announce itself as a teacher or write into another learner's
//!   dataset, and a session without credentials is refused at the handshake.

use crate::error::FleetError;
use common::wire::keys;
use serde::Deserialize;
use serde_json::{json, Value};
use std::path::Path;
use zenoh::Config;

/// Who may be in the fleet, by user name.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Members {
    #[serde(default)]
    pub learners: Vec<String>,
    #[serde(default)]
    pub teachers: Vec<String>,
    #[serde(default)]
    pub observers: Vec<String>,
}

impl Members {
    pub fn load(path: &Path) -> Result<Members, FleetError> {
        let bad = |message: String| FleetError::Config {
            file: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let m: Members = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        for (field, names) in [
            ("learners", &m.learners),
            ("teachers", &m.teachers),
            ("observers", &m.observers),
        ] {
            for (i, n) in names.iter().enumerate() {
                keys::check_name(n).map_err(|e| bad(format!("{field}[{i}]: {e}")))?;
            }
        }
        Ok(m)
    }

    /// zenoh's `access_control` section for these members.
    pub fn access_control(&self) -> Value {
        let root = keys::ROOT;
        let mut rules = Vec::new();
        let mut subjects = Vec::new();
        let mut policies = Vec::new();
        let mut rule = |id: &str, messages: &[&str], flows: &[&str], key_exprs: Vec<String>| {
            rules.push(json!({
                "id": id, "messages": messages, "flows": flows,
                "permission": "allow", "key_exprs": key_exprs,
            }));
        };
        for (i, l) in self.learners.iter().enumerate() {
            let own = format!("learner{i}-own");
            rule(
                &own,
                &["put", "declare_subscriber"],
                &["ingress", "egress"],
                vec![
                    keys::dataset_records(l).expect("checked at load"),
                    keys::dataset_ack(l).expect("checked at load"),
                ],
            );
            subjects.push(json!({ "id": format!("learner{i}"), "usernames": [l] }));
            policies.push(json!({
                "rules": [own, "learners-ask", "learners-see-the-store", "learners-see-the-broker"],
                "subjects": [format!("learner{i}")],
            }));
        }
        rule(
            "learners-ask",
            &["query", "reply"],
            &["ingress", "egress"],
            vec![
                format!("{root}/broker/**"),
                format!("{root}/teachers/*/repertoire"),
            ],
        );
        // A learner's publisher sends only once it knows of a subscriber: it must see the
        // broker's (whose key covers every learner's records; putting stays its own key only).
        rule(
            "learners-see-the-store",
            &["declare_subscriber"],
            &["egress"],
            vec![keys::all_dataset_records()],
        );
        // Likewise a learner's querier asks only a queryable it knows of: it sees the broker's
        // and the teachers' repertoires (declaring one stays forbidden: egress only).
        rule(
            "learners-see-the-broker",
            &["declare_queryable"],
            &["egress"],
            vec![
                format!("{root}/broker/**"),
                format!("{root}/teachers/*/repertoire"),
            ],
        );
        rule(
            "teachers-serve",
            &["liveliness_token", "declare_queryable", "query", "reply"],
            &["ingress", "egress"],
            vec![format!("{root}/teachers/**")],
        );
        rule(
            "observers-look",
            &["query", "reply"],
            &["ingress", "egress"],
            vec![keys::broker_teachers()],
        );
        for (role, names, r) in [
            ("teachers", &self.teachers, "teachers-serve"),
            ("observers", &self.observers, "observers-look"),
        ] {
            if !names.is_empty() {
                subjects.push(json!({ "id": role, "usernames": names }));
                policies.push(json!({ "rules": [r], "subjects": [role] }));
            }
        }
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
    }
}

/// Applies the router's side: the credentials dictionary and the members' access control.
pub fn secure_router(
    c: &mut Config,
    credentials: &Path,
    members: &Members,
) -> Result<(), FleetError> {
    let bad = |message: String| FleetError::Config {
        file: credentials.to_path_buf(),
        message,
    };
    let abs = std::fs::canonicalize(credentials).map_err(|e| bad(format!("{e}")))?;
    c.insert_json5(
        "transport/auth/usrpwd/dictionary_file",
        &json!(abs.display().to_string()).to_string(),
    )
    .map_err(|e| bad(e.to_string()))?;
    c.insert_json5("access_control", &members.access_control().to_string())
        .map_err(|e| bad(format!("access control: {e}")))?;
    Ok(())
}

/// Applies a member's side: its user name and its password from the credentials file.
pub fn secure_member(c: &mut Config, credentials: &Path, user: &str) -> Result<(), FleetError> {
    let bad = |message: String| FleetError::Config {
        file: credentials.to_path_buf(),
        message,
    };
    let text =
        std::fs::read_to_string(credentials).map_err(|e| bad(format!("cannot read: {e}")))?;
    let password = text
        .lines()
        .filter_map(|l| l.split_once(':'))
        .find(|(u, _)| *u == user)
        .map(|(_, p)| p.trim_end().to_string())
        .ok_or_else(|| bad(format!("no line for user `{user}`")))?;
    for (k, v) in [("user", user.to_string()), ("password", password)] {
        c.insert_json5(&format!("transport/auth/usrpwd/{k}"), &json!(v).to_string())
            .map_err(|e| bad(e.to_string()))?;
    }
    Ok(())
}
