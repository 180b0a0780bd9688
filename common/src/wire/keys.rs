//! Every key expression of the fleet, built in one place (docs/protocol.md, "Key expressions").

use thiserror::Error;

/// The root of every key.
pub const ROOT: &str = "sgim";

#[derive(Debug, Error, Clone, PartialEq)]
#[error("`{0}` is not a valid fleet name: 1 to 64 of A-Z a-z 0-9 _ - .")]
pub struct NameError(pub String);

/// A learner's or a teacher's name, as it appears in keys.
pub fn check_name(name: &str) -> Result<&str, NameError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if ok {
        Ok(name)
    } else {
        Err(NameError(name.to_string()))
    }
}

/// Liveliness token a teacher holds while it serves: `sgim/teachers/NAME`.
pub fn teacher_token(name: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/teachers/{}", check_name(name)?))
}

/// What the broker watches to keep its registry: every teacher's token.
pub fn teacher_tokens() -> String {
    format!("{ROOT}/teachers/*")
}

/// A teacher's demonstration queryable: `sgim/teachers/NAME/demo`.
pub fn teacher_demo(name: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/teachers/{}/demo", check_name(name)?))
}

/// A teacher's announcement (its TeacherAnnouncement, queryable): `sgim/teachers/NAME/info`.
pub fn teacher_info(name: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/teachers/{}/info", check_name(name)?))
}

/// A teacher's repertoire queryable (reply: Repertoire): `sgim/teachers/NAME/repertoire`.
pub fn teacher_repertoire(name: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/teachers/{}/repertoire", check_name(name)?))
}

/// The broker's registry queryable (reply: TeacherList).
pub fn broker_teachers() -> String {
    format!("{ROOT}/broker/teachers")
}

/// The broker's routing queryable for demonstration requests.
pub fn broker_demo() -> String {
    format!("{ROOT}/broker/demo")
}

/// Where a learner publishes its procedure records: `sgim/datasets/LEARNER/records`.
pub fn dataset_records(learner: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/datasets/{}/records", check_name(learner)?))
}

/// Where the broker acknowledges a learner's records: `sgim/datasets/LEARNER/ack`.
pub fn dataset_ack(learner: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/datasets/{}/ack", check_name(learner)?))
}

/// Every learner's records, for the broker's subscriber.
pub fn all_dataset_records() -> String {
    format!("{ROOT}/datasets/*/records")
}

/// The broker's dataset queryable (batch transfer at a learner's start, live queries):
/// `sgim/broker/datasets/LEARNER`.
pub fn dataset_query(learner: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/broker/datasets/{}", check_name(learner)?))
}

/// Every dataset queryable key, for the broker's one queryable.
pub fn all_dataset_queries() -> String {
    format!("{ROOT}/broker/datasets/*")
}

/// Where a physical robot's driver publishes its measured joints (JointSamples):
/// `sgim/robots/ROBOT/joints`.
pub fn robot_joints(robot: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/robots/{}/joints", check_name(robot)?))
}

/// A robot's table process's queryable (TableCommand; reply TableReport):
/// `sgim/tables/ROBOT/command`.
pub fn table_command(robot: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/tables/{}/command", check_name(robot)?))
}

/// Where a robot's table publishes each touch as it happens (TableReport):
/// `sgim/tables/ROBOT/touches`.
pub fn table_touches(robot: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/tables/{}/touches", check_name(robot)?))
}

/// Liveliness token of a robot's table process while it serves: `sgim/tables/ROBOT`.
pub fn table_token(robot: &str) -> Result<String, NameError> {
    Ok(format!("{ROOT}/tables/{}", check_name(robot)?))
}

/// The learner a key of the form `sgim/<middle>/LEARNER[/<suffix>]` names, if valid.
pub fn learner_in<'a>(key: &'a str, middle: &str, suffix: &str) -> Option<&'a str> {
    let rest = key
        .strip_prefix(ROOT)?
        .strip_prefix('/')?
        .strip_prefix(middle)?;
    let rest = rest.strip_prefix('/')?;
    let name = if suffix.is_empty() {
        rest
    } else {
        rest.strip_suffix(suffix)?.strip_suffix('/')?
    };
    check_name(name).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_cannot_escape_their_key() {
        assert_eq!(
            teacher_demo("ActionTeacher0").unwrap(),
            "sgim/teachers/ActionTeacher0/demo"
        );
        for bad in ["", "a/b", "*", "**", "a b", "$x", "é"] {
            assert!(teacher_demo(bad).is_err(), "{bad:?}");
        }
        assert!(check_name(&"x".repeat(65)).is_err());
        assert_eq!(
            learner_in("sgim/datasets/right/records", "datasets", "records"),
            Some("right")
        );
        assert_eq!(
            learner_in("sgim/broker/datasets/left", "broker/datasets", ""),
            Some("left")
        );
        assert_eq!(
            learner_in("sgim/datasets/a/b/records", "datasets", "records"),
            None
        );
    }
}
