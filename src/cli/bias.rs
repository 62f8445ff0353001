//! `fastslow bias`: inspect bias sets and turn currents into bias words.

use std::io::Write;

use anyhow::Context;
use clap::{Args as ClapArgs, Subcommand};
use fastslow::davis346::bias::{
    BiasAddress, BiasKind, BiasValue, CoarseFine, CurrentModel, NamedBiasSet, Sex, format_current,
    parse_current,
};

/// Arguments of `fastslow bias`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(subcommand)]
    command: BiasCommand,
}

#[derive(Debug, Subcommand)]
enum BiasCommand {
    /// Print every bias of a set: name, address, kind, coarse, fine, word, current.
    List {
        /// Which set: libcaer, jaer (the paper's default-parameters baseline) or paper-init.
        #[arg(long, default_value = "jaer")]
        set: String,
        /// Current model for the current column: jaer or libcaer.
        #[arg(long, default_value = "jaer")]
        model: String,
    },
    /// Print the coarse, fine and word that program CURRENT into BIAS.
    Word {
        /// Bias name, e.g. PrBp or RefrBp.
        bias: String,
        /// Current with a unit, e.g. 44.16pA, 10.25nA, 2uA.
        current: String,
        /// Current model: jaer (the paper's) or libcaer.
        #[arg(long, default_value = "jaer")]
        model: String,
    },
}

/// Runs `fastslow bias`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        BiasCommand::List { set, model } => list(&set, &model),
        BiasCommand::Word {
            bias,
            current,
            model,
        } => word(&bias, &current, &model),
    }
}

fn list(set: &str, model: &str) -> anyhow::Result<()> {
    let set: NamedBiasSet = set.parse()?;
    let model: CurrentModel = model.parse()?;
    let biases = set.biases();
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<18} {:>4}  {:<8} {:>6} {:>4} {:>6}  current",
        "name", "addr", "kind", "coarse", "fine", "word"
    )?;
    for (bias, word) in biases.iter() {
        let (kind, coarse, fine, current) = match biases.value(bias) {
            BiasValue::CoarseFine(cf) => {
                let kind = match cf.sex {
                    Sex::N => "CF-N",
                    Sex::P => "CF-P",
                };
                let current = if cf.enabled {
                    format_current(cf.current_amperes(model))
                } else {
                    "disabled".to_owned()
                };
                (kind, cf.coarse.to_string(), cf.fine.to_string(), current)
            }
            BiasValue::Vdac(v) => (
                "VDAC",
                "-".into(),
                "-".into(),
                format!("{:.3} V", v.volts()),
            ),
            BiasValue::ShiftedSource(s) => (
                "SS",
                "-".into(),
                "-".into(),
                format!("ref {} reg {}", s.ref_value, s.reg_value),
            ),
        };
        writeln!(
            out,
            "{:<18} {:>4}  {:<8} {:>6} {:>4} 0x{:04X}  {current}",
            bias.name(),
            bias.addr(),
            kind,
            coarse,
            fine,
            word
        )?;
    }
    Ok(())
}

fn word(bias: &str, current: &str, model: &str) -> anyhow::Result<()> {
    let bias: BiasAddress = bias.parse()?;
    let amperes = parse_current(current)?;
    let model: CurrentModel = model.parse()?;
    let BiasKind::CoarseFine(sex) = bias.kind() else {
        anyhow::bail!("{bias} is not a coarse/fine current bias");
    };
    let cf = CoarseFine::from_current(amperes, sex, model)
        .with_context(|| format!("cannot program {current} into {bias}"))?;
    println!(
        "coarse={} fine={} word=0x{:04X} current={}",
        cf.coarse,
        cf.fine,
        cf.to_word(),
        format_current(cf.current_amperes(model))
    );
    Ok(())
}
