//! `seafused`: the on-board service.
fn main() -> anyhow::Result<()> {
    anyhow::bail!("seafused: the service is not built yet (issue 8)")
}
