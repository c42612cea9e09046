use clap::Parser;

fn main() {
    let cli = aviary::cli::Cli::parse();
    if let Err(err) = aviary::cli::run(cli) {
        eprintln!("error: {}", aviary::cli::error_text(&err));
        std::process::exit(aviary::cli::exit_code(&err));
    }
}
