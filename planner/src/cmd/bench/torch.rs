//! The PyTorch side of the benches: `bench/navone_torch.py` (the network rebuilt in PyTorch
//! on the same files: parity, a training step, and forward passes served in blocks, f32 or
//! under bf16 autocast) and `bench/text_torch.py` (sentence-transformers on the same
//! sentences), each a Python process of `NAVONE_TORCH_PYTHON`.

use anyhow::{bail, Context, Result};
use navone_planner::text::default_dir;
use std::path::Path;
use std::process::Command;

const NO_PYTHON: &str = "cannot run the Python with PyTorch (NAVONE_TORCH_PYTHON, else python3; `scripts/python-env.sh torch` makes one)";

/// The Python that runs the PyTorch side: `NAVONE_TORCH_PYTHON` (`scripts/python-env.sh torch`
/// prints one), else `python3`.
fn python() -> Command {
    Command::new(std::env::var_os("NAVONE_TORCH_PYTHON").unwrap_or_else(|| "python3".into()))
}

fn bench_script(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../bench")
        .join(name)
}

fn torch_script() -> std::path::PathBuf {
    bench_script("navone_torch.py")
}

/// `bench/navone_torch.py MODE DIR --threads N`.
fn torch_command(mode: &str, dir: &Path, threads: usize) -> Command {
    let mut c = python();
    c.arg(torch_script())
        .arg(mode)
        .arg(dir)
        .args(["--threads", &threads.to_string()]);
    c
}

/// Runs `bench/navone_torch.py MODE DIR` with the thread count, repetitions and `extra`
/// arguments; returns the JSON it prints.
pub(super) fn torch(
    mode: &str,
    dir: &Path,
    threads: usize,
    reps: usize,
    extra: &[&str],
) -> Result<serde_json::Value> {
    let out = torch_command(mode, dir, threads)
        .args(["--reps", &reps.to_string()])
        .args(extra)
        .output()
        .context(NO_PYTHON)?;
    if !out.status.success() {
        bail!(
            "{} {mode} failed:\n{}",
            torch_script().display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(serde_json::from_slice(&out.stdout)?)
}

/// A Python process of `bench/` that answers one line per request line, after `ready`.
struct PyServer {
    child: std::process::Child,
    replies: std::io::BufReader<std::process::ChildStdout>,
    script: std::path::PathBuf,
}

impl PyServer {
    fn start(mut command: Command, script: std::path::PathBuf) -> Result<Self> {
        use std::process::Stdio;
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .context(NO_PYTHON)?;
        let stdout = child.stdout.take().context("python's stdout")?;
        let mut server = Self {
            child,
            replies: std::io::BufReader::new(stdout),
            script,
        };
        let line = server.reply()?;
        if line != "ready" {
            bail!("{}: expected ready, got {line:?}", server.script.display());
        }
        Ok(server)
    }

    fn reply(&mut self) -> Result<String> {
        use std::io::BufRead;
        let mut line = String::new();
        if self.replies.read_line(&mut line)? == 0 {
            let status = self.child.wait()?;
            bail!(
                "{} ended ({status}); its errors are above",
                self.script.display()
            );
        }
        Ok(line.trim().to_owned())
    }

    fn ask(&mut self, request: &str) -> Result<String> {
        use std::io::Write;
        let stdin = self.child.stdin.as_mut().context("python's stdin")?;
        writeln!(stdin, "{request}")?;
        stdin.flush()?;
        self.reply()
    }
}

impl Drop for PyServer {
    fn drop(&mut self) {
        // Closing stdin ends its loop.
        drop(self.child.stdin.take());
        let _ = self.child.wait();
    }
}

/// `bench/navone_torch.py serve`: blocks of PyTorch forward passes on request.
pub(super) struct TorchServer(PyServer);

impl TorchServer {
    /// In f32, or with `bf16` under PyTorch's CPU autocast to bf16.
    pub(super) fn start(dir: &Path, threads: usize, bf16: bool) -> Result<Self> {
        let mut c = torch_command("serve", dir, threads);
        if bf16 {
            c.arg("--bf16");
        }
        Ok(Self(PyServer::start(c, torch_script())?))
    }

    /// The largest |logit difference| of its forward from candle's f32 logits.
    pub(super) fn diff(&mut self) -> Result<f64> {
        let line = self.0.ask("diff")?;
        line.parse()
            .with_context(|| format!("bench/navone_torch.py serve replied {line:?} to diff"))
    }

    /// A warm-up forward pass, then `n` timed ones back to back: their times in ms.
    pub(super) fn block(&mut self, n: usize) -> Result<Vec<f64>> {
        let line = self.0.ask(&n.to_string())?;
        let times = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<Vec<f64>, _>>()
            .with_context(|| format!("bench/navone_torch.py serve replied {line:?}"))?;
        if times.len() != n {
            bail!(
                "bench/navone_torch.py serve sent {} times for {n}",
                times.len()
            );
        }
        Ok(times)
    }
}

/// `bench/text_torch.py`: the text encoder in sentence-transformers on the same files.
pub(super) struct SentenceTransformers(PyServer);

/// What sentence-transformers measured for a list of sentences, one entry each.
#[derive(serde::Deserialize, Default)]
pub(super) struct SentenceTimes {
    /// `SentenceTransformer.encode`: tokenise, forward, pooling.
    pub encode_ms: Vec<f64>,
    /// The bare BERT forward on the tokenised input.
    pub forward_ms: Vec<f64>,
    pub embeddings: Vec<Vec<f32>>,
}

impl SentenceTransformers {
    pub(super) fn start(threads: usize) -> Result<Self> {
        let script = bench_script("text_torch.py");
        let mut c = python();
        c.arg(&script)
            .arg(default_dir())
            .args(["--threads", &threads.to_string()]);
        Ok(Self(PyServer::start(c, script)?))
    }

    pub(super) fn encode(&mut self, sentences: &[&str]) -> Result<SentenceTimes> {
        let line = self.0.ask(&serde_json::to_string(sentences)?)?;
        let t: SentenceTimes = serde_json::from_str(&line)
            .with_context(|| format!("bench/text_torch.py replied {line:?}"))?;
        if t.encode_ms.len() != sentences.len() || t.embeddings.len() != sentences.len() {
            bail!("bench/text_torch.py answered for another number of sentences: {line:?}");
        }
        Ok(t)
    }
}
