//! Writes a file so that readers see either the old content or the whole new content: the
//! bytes go to a temporary file beside the target (a name `tempfile` makes unique per
//! process and per thread), are synced, then renamed over it. Every writer of the project
//! goes through here: raw bytes, pretty JSON and PNG images.

use std::fs;
use std::io::{self, Write};
use std::path::Path;

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Streams content into `path` atomically: `fill` writes into a temporary file, which is
/// renamed over `path` only if `fill` succeeds. On error the temporary file is removed and
/// whatever was at `path` stays untouched.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut io::BufWriter<&mut fs::File>) -> io::Result<()>,
) -> io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(name);
    prefix.push(".");
    // Dropped on any error below, which removes the temporary file. Created with the mode a
    // plain create would give (0666 less the umask), not tempfile's owner-only default.
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666))
        .tempfile_in(dir)?;
    {
        let mut w = io::BufWriter::new(tmp.as_file_mut());
        fill(&mut w)?;
        w.flush()?;
    }
    tmp.as_file().sync_all()?;
    tmp.persist(path).map(|_| ()).map_err(|e| e.error)
}

/// Writes `value` as pretty JSON to `path` atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> io::Result<()> {
    write_atomic_with(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(io::Error::other)
    })
}

/// Writes an image as PNG to `path` atomically.
pub fn write_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> io::Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    write_atomic_with(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(io::Error::other)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"old").unwrap();
        let err = write_atomic_with(&p, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("boom"))
        });
        assert!(err.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "temp file left behind"
        );
        write_atomic(&p, b"new").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"new");
        assert_eq!(fs::read(&p).unwrap(), b"new");
        use std::os::unix::fs::PermissionsExt;
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o777;
        let plain = dir.path().join("plain.txt");
        fs::File::create(&plain).unwrap();
        assert_eq!(mode(&p), mode(&plain), "the mode a plain create gives");
    }

    #[test]
    fn writers_on_many_threads_never_leave_a_mixed_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("shared.json");
        std::thread::scope(|s| {
            for t in 0..8u8 {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..20 {
                        write_json(p, &vec![t; 4096]).unwrap();
                    }
                });
            }
        });
        let v: Vec<u8> = serde_json::from_slice(&fs::read(&p).unwrap()).unwrap();
        assert_eq!(v.len(), 4096);
        assert!(v.iter().all(|&x| x == v[0]), "bytes of two writers mixed");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
