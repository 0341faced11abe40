//! Blob storage for uploads and results, behind a small trait (a local folder today; an
//! object store follows). Keys are relative paths such as `jobs/{id}/input.ply`.
//!
//! Uploads never pass through memory whole: the API streams them into a scratch file (see
//! [`BlobStore::scratch_path`]) and then hands the finished file to [`BlobStore::put_file`].

use std::io;
use std::path::{Component, Path, PathBuf};

use bytes::Bytes;
use futures::future::BoxFuture;
use futures::stream::BoxStream;
use futures::StreamExt;

#[derive(Debug, thiserror::Error)]
pub enum BlobError {
    #[error("no such blob `{0}`")]
    NotFound(String),
    #[error("invalid blob key `{0}`")]
    BadKey(String),
    #[error("I/O error on `{key}`: {source}")]
    Io { key: String, source: io::Error },
}

pub type BlobResult<T> = Result<T, BlobError>;

/// A readable blob: its length and a stream of its bytes.
pub struct BlobReader {
    pub len: u64,
    pub stream: BoxStream<'static, io::Result<Bytes>>,
}

pub trait BlobStore: Send + Sync + 'static {
    /// A fresh path in local scratch space (same filesystem as the blobs for a local store)
    /// where a caller may write a file before [`put_file`](Self::put_file).
    fn scratch_path(&self, hint: &str) -> PathBuf;

    /// Moves (or uploads) the finished local file `src` to `key`; returns its size.
    fn put_file<'a>(&'a self, key: &'a str, src: &'a Path) -> BoxFuture<'a, BlobResult<u64>>;

    /// A local path from which `key` can be read by blocking code (the mesh readers). A
    /// local store returns the file itself; a remote one would download into scratch.
    fn local_path<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<PathBuf>>;

    /// Streams `key`.
    fn open<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<BlobReader>>;

    fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<bool>>;

    /// Deletes every blob under `prefix` (a key ending in `/`); absent is fine.
    fn delete_prefix<'a>(&'a self, prefix: &'a str) -> BoxFuture<'a, BlobResult<()>>;

    /// Checks the storage accepts writes (readiness).
    fn check_writable(&self) -> BoxFuture<'_, BlobResult<()>>;

    /// The job folders present (`jobs/{id}/`), with their age; used to sweep folders left
    /// by a crash between storing an upload and inserting its job.
    fn list_jobs(&self) -> BoxFuture<'_, BlobResult<Vec<(String, std::time::Duration)>>>;
}

/// Blobs as files under `{data_dir}/blobs`, scratch files under `{data_dir}/tmp`.
pub struct LocalBlobs {
    root: PathBuf,
    scratch: PathBuf,
}

impl LocalBlobs {
    /// Creates the folders; empties scratch (files left by a crashed process).
    pub fn open(data_dir: &Path) -> io::Result<LocalBlobs> {
        let root = data_dir.join("blobs");
        let scratch = data_dir.join("tmp");
        std::fs::create_dir_all(&root)?;
        if scratch.exists() {
            let _ = std::fs::remove_dir_all(&scratch);
        }
        std::fs::create_dir_all(&scratch)?;
        Ok(LocalBlobs { root, scratch })
    }

    fn path(&self, key: &str) -> BlobResult<PathBuf> {
        let rel = Path::new(key.trim_end_matches('/'));
        let ok = !key.is_empty() && rel.components().all(|c| matches!(c, Component::Normal(_)));
        if !ok {
            return Err(BlobError::BadKey(key.to_string()));
        }
        Ok(self.root.join(rel))
    }
}

fn io_err(key: &str) -> impl FnOnce(io::Error) -> BlobError + '_ {
    move |source| {
        if source.kind() == io::ErrorKind::NotFound {
            BlobError::NotFound(key.to_string())
        } else {
            BlobError::Io { key: key.to_string(), source }
        }
    }
}

impl BlobStore for LocalBlobs {
    fn scratch_path(&self, hint: &str) -> PathBuf {
        let safe: String = hint.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '.' || *c == '-').take(40).collect();
        self.scratch.join(format!("{}-{safe}", uuid::Uuid::new_v4().simple()))
    }

    fn put_file<'a>(&'a self, key: &'a str, src: &'a Path) -> BoxFuture<'a, BlobResult<u64>> {
        Box::pin(async move {
            let dst = self.path(key)?;
            if let Some(parent) = dst.parent() {
                tokio::fs::create_dir_all(parent).await.map_err(io_err(key))?;
            }
            // Make the content durable before it becomes visible under its key.
            let f = tokio::fs::File::open(src).await.map_err(io_err(key))?;
            f.sync_all().await.map_err(io_err(key))?;
            let len = f.metadata().await.map_err(io_err(key))?.len();
            drop(f);
            tokio::fs::rename(src, &dst).await.map_err(io_err(key))?;
            Ok(len)
        })
    }

    fn local_path<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<PathBuf>> {
        Box::pin(async move {
            let p = self.path(key)?;
            tokio::fs::metadata(&p).await.map_err(io_err(key))?;
            Ok(p)
        })
    }

    fn open<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<BlobReader>> {
        Box::pin(async move {
            let p = self.path(key)?;
            let f = tokio::fs::File::open(&p).await.map_err(io_err(key))?;
            let len = f.metadata().await.map_err(io_err(key))?.len();
            let stream = tokio_util::io::ReaderStream::with_capacity(f, 64 * 1024).boxed();
            Ok(BlobReader { len, stream })
        })
    }

    fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<bool>> {
        Box::pin(async move {
            let p = self.path(key)?;
            Ok(tokio::fs::try_exists(&p).await.unwrap_or(false))
        })
    }

    fn delete_prefix<'a>(&'a self, prefix: &'a str) -> BoxFuture<'a, BlobResult<()>> {
        Box::pin(async move {
            let p = self.path(prefix)?;
            match tokio::fs::metadata(&p).await {
                Ok(m) if m.is_dir() => tokio::fs::remove_dir_all(&p).await,
                Ok(_) => tokio::fs::remove_file(&p).await,
                Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
                Err(e) => Err(e),
            }
            .or_else(|e| if e.kind() == io::ErrorKind::NotFound { Ok(()) } else { Err(e) })
            .map_err(io_err(prefix))
        })
    }

    fn check_writable(&self) -> BoxFuture<'_, BlobResult<()>> {
        Box::pin(async move {
            let p = self.scratch_path("ready");
            tokio::fs::write(&p, b"ok").await.map_err(io_err("tmp"))?;
            let _ = tokio::fs::remove_file(&p).await;
            Ok(())
        })
    }

    fn list_jobs(&self) -> BoxFuture<'_, BlobResult<Vec<(String, std::time::Duration)>>> {
        Box::pin(async move {
            let dir = self.root.join("jobs");
            let mut out = Vec::new();
            let mut rd = match tokio::fs::read_dir(&dir).await {
                Ok(rd) => rd,
                Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(out),
                Err(e) => return Err(io_err("jobs/")(e)),
            };
            while let Some(entry) = rd.next_entry().await.map_err(io_err("jobs/"))? {
                let Some(name) = entry.file_name().to_str().map(|s| s.to_string()) else { continue };
                let age = entry
                    .metadata()
                    .await
                    .ok()
                    .and_then(|m| m.modified().ok())
                    .and_then(|t| t.elapsed().ok())
                    .unwrap_or_default();
                out.push((name, age));
            }
            Ok(out)
        })
    }
}

/// Blob key of a job's folder.
pub fn job_prefix(id: &str) -> String {
    format!("jobs/{id}/")
}

/// Blob key of a job's upload.
pub fn input_key(id: &str, ext: &str) -> String {
    format!("jobs/{id}/input.{ext}")
}

/// Blob key of a result (`attempt` keeps a late duplicate run from clobbering another's).
pub fn result_key(id: &str, attempt: i64, ext: &str) -> String {
    format!("jobs/{id}/result-{attempt}.{ext}")
}
