//! `icesight registers`: the Modbus register map, as Markdown or JSON.

/// Arguments of `icesight registers`.
#[derive(Debug, clap::Args)]
pub struct RegistersArgs {
    /// Print the map as JSON instead of Markdown.
    #[arg(long)]
    pub json: bool,
}

/// Prints the map.
pub fn run(args: &RegistersArgs) -> Result<(), super::CliError> {
    if args.json {
        println!("{}", crate::modbus::json());
    } else {
        print!("{}", crate::modbus::markdown());
    }
    Ok(())
}
