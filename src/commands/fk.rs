use anyhow::{bail, Context, Result};
use common::robot::RobotModel;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The robot's URDF.
    #[arg(long)]
    urdf: PathBuf,
    /// Which arm: its chain runs from --base to yumi_tip_r or yumi_tip_l unless --tip is given.
    #[arg(long, value_parser = ["right", "left"])]
    arm: String,
    /// Joint angles in radians, chain order, comma separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    joints: Vec<f64>,
    /// Base link of the chain.
    #[arg(long, default_value = "yumi_body")]
    base: String,
    /// Tip link of the chain (default: the arm's fingertip).
    #[arg(long)]
    tip: Option<String>,
}

pub fn run(a: Args) -> Result<()> {
    let model = RobotModel::load(&a.urdf)?;
    let side = if a.arm == "right" { "r" } else { "l" };
    let tip = a.tip.unwrap_or_else(|| format!("yumi_tip_{side}"));
    let chain = model
        .chain(&a.base, &tip)
        .with_context(|| format!("building the chain {} -> {tip}", a.base))?;
    if a.joints.len() != chain.dof() {
        bail!(
            "--joints has {} values, the chain {} -> {tip} has {} joints",
            a.joints.len(),
            a.base,
            chain.dof()
        );
    }
    if let Some((i, v)) = a.joints.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        bail!("--joints[{i}] = {v} is not a finite number");
    }
    let p = chain.tip_position(&a.joints);
    super::print_json(&json!({"tip": [p.x, p.y, p.z], "base": a.base, "tip_link": tip}))
}
