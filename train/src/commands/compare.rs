//! `train compare`: evaluations side by side. This module owns the command and its
//! output; reading the evaluations and the comparison are `train::compare`'s.

use train::cli::CompareArgs;

use super::{to_json, CommandResult, Context, RunError};

/// Runs `train compare`: prints the table and writes the comparison to `--out`.
pub fn run(args: &CompareArgs, _: &Context) -> CommandResult {
    let (table, outputs) = compare(args)?;
    print!("{table}");
    println!("outputs in {}", args.out.display());
    to_json(&outputs)
}

fn compare(
    args: &CompareArgs,
) -> Result<(String, train::report::compare::ComparisonOutputs), RunError> {
    let evaluations = args
        .evals
        .iter()
        .map(|dir| train::report::compare::Evaluation::read(dir))
        .collect::<Result<Vec<_>, _>>()?;
    let outputs = train::report::compare::write_comparison(&args.out, &evaluations)?;
    Ok((
        train::report::compare::compare_markdown(&evaluations),
        outputs,
    ))
}
