//! One module per subcommand.

pub mod agent;
pub mod broker;
pub mod egm_sim;
pub mod experiment;
pub mod explore;
pub mod fk;
pub mod fleet;
pub mod live;
pub mod net;
pub mod progress;
pub mod record;
pub mod report;
pub mod run;
pub mod table;
pub mod teacher;
pub mod teachers;
pub mod world;

/// Prints a value as one line of JSON on stdout.
pub fn print_json(v: &serde_json::Value) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string(v)?);
    Ok(())
}
