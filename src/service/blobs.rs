//! Blob storage for uploads and results, behind a small trait: a local folder ([`LocalBlobs`],
//! the default) or an S3-compatible object store ([`ObjectBlobs`], `MESHMEND_BLOB_URL=s3://…`,
//! through the `object_store` crate). Keys are relative paths such as `jobs/{id}/input.ply`.
//!
//! Nothing passes through memory whole: the API streams an upload into a scratch file (see
//! [`BlobStore::scratch_path`]) and hands the finished file to [`BlobStore::put_file`], which
//! renames it (local) or streams it up in multipart parts (object store); downloads stream
//! from the store to the client; the worker gets a local file to read ([`BlobStore::local_path`]:
//! the blob itself, or a streamed download into scratch, deleted when dropped).

use std::io;
use std::path::{Component, Path, PathBuf};

use bytes::Bytes;
use futures::StreamExt;
use futures::future::BoxFuture;
use futures::stream::BoxStream;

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

/// A local file holding a blob's bytes; a temporary copy is deleted when this is dropped.
pub struct LocalFile {
    path: PathBuf,
    temporary: bool,
}

impl LocalFile {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for LocalFile {
    fn drop(&mut self) {
        if self.temporary {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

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

    /// A local file from which `key` can be read by blocking code (the mesh readers). A
    /// local store returns the file itself; an object store downloads it into scratch.
    fn local_path<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<LocalFile>>;

    /// Short name for logs (`local`, `s3`).
    fn kind(&self) -> &'static str;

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
            BlobError::Io {
                key: key.to_string(),
                source,
            }
        }
    }
}

impl BlobStore for LocalBlobs {
    fn scratch_path(&self, hint: &str) -> PathBuf {
        let safe: String = hint
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '.' || *c == '-')
            .take(40)
            .collect();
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

    fn local_path<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<LocalFile>> {
        Box::pin(async move {
            let p = self.path(key)?;
            tokio::fs::metadata(&p).await.map_err(io_err(key))?;
            Ok(LocalFile { path: p, temporary: false })
        })
    }

    fn kind(&self) -> &'static str {
        "local"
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
                let Some(name) = entry.file_name().to_str().map(|s| s.to_string()) else {
                    continue;
                };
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

// ---- object store (S3-compatible) ------------------------------------------------------------

use object_store::path::Path as ObjPath;
use object_store::{GetOptions, ObjectStore};

/// Part size of multipart uploads (S3's minimum is 5 MiB); also the most a single upload
/// buffers per in-flight part.
const PART_BYTES: usize = 8 << 20;

/// Blobs in an S3-compatible bucket under a prefix; scratch files in `{data_dir}/tmp`.
pub struct ObjectBlobs {
    store: Arc<dyn ObjectStore>,
    prefix: String,
    scratch: PathBuf,
    name: String,
}

use std::sync::Arc;

fn obj_err(key: &str, e: object_store::Error) -> BlobError {
    match e {
        object_store::Error::NotFound { .. } => BlobError::NotFound(key.to_string()),
        other => BlobError::Io {
            key: key.to_string(),
            source: io::Error::other(other.to_string()),
        },
    }
}

impl ObjectBlobs {
    /// `url` is `s3://BUCKET[/PREFIX]`; credentials, region and options come from the
    /// standard `AWS_*` variables; `endpoint` selects an S3-compatible server (path-style
    /// requests, plain HTTP allowed).
    pub fn open(url: &str, endpoint: Option<&str>, data_dir: &Path) -> Result<ObjectBlobs, String> {
        let rest = url.strip_prefix("s3://").ok_or_else(|| format!("`{url}` is not an s3:// URL"))?;
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        if bucket.is_empty() {
            return Err(format!("`{url}` names no bucket"));
        }
        let mut b = object_store::aws::AmazonS3Builder::from_env().with_bucket_name(bucket);
        if let Some(ep) = endpoint {
            b = b
                .with_endpoint(ep)
                .with_virtual_hosted_style_request(false)
                .with_allow_http(ep.starts_with("http://"));
        }
        if std::env::var_os("AWS_REGION").is_none() && std::env::var_os("AWS_DEFAULT_REGION").is_none() {
            b = b.with_region("us-east-1");
        }
        let store = b.build().map_err(|e| format!("S3 store `{url}`: {e}"))?;
        let scratch = data_dir.join("tmp");
        // Files left in scratch by a crashed process are of no use.
        if scratch.exists() {
            let _ = std::fs::remove_dir_all(&scratch);
        }
        std::fs::create_dir_all(&scratch).map_err(|e| format!("scratch folder {}: {e}", scratch.display()))?;
        let prefix = prefix.trim_matches('/').to_string();
        Ok(ObjectBlobs {
            store: Arc::new(store),
            prefix,
            scratch,
            name: url.to_string(),
        })
    }

    /// The store's path of a key (rejects keys with empty, `.` or `..` segments).
    fn obj(&self, key: &str) -> BlobResult<ObjPath> {
        let rel = key.trim_end_matches('/');
        if rel.is_empty() || rel.split('/').any(|seg| seg.is_empty() || seg == "." || seg == "..") {
            return Err(BlobError::BadKey(key.to_string()));
        }
        let full = if self.prefix.is_empty() {
            rel.to_string()
        } else {
            format!("{}/{rel}", self.prefix)
        };
        ObjPath::parse(full).map_err(|_| BlobError::BadKey(key.to_string()))
    }

    pub fn describe(&self) -> &str {
        &self.name
    }
}

impl BlobStore for ObjectBlobs {
    fn scratch_path(&self, hint: &str) -> PathBuf {
        let safe: String = hint
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '.' || *c == '-')
            .take(40)
            .collect();
        self.scratch.join(format!("{}-{safe}", uuid::Uuid::new_v4().simple()))
    }

    fn put_file<'a>(&'a self, key: &'a str, src: &'a Path) -> BoxFuture<'a, BlobResult<u64>> {
        Box::pin(async move {
            use tokio::io::AsyncWriteExt;
            let path = self.obj(key)?;
            let mut f = tokio::fs::File::open(src).await.map_err(io_err(key))?;
            let len = f.metadata().await.map_err(io_err(key))?.len();
            // Up to one part is a single PUT; larger files go up as a multipart upload, a few
            // parts in flight, never the whole file in memory.
            let mut w = object_store::buffered::BufWriter::with_capacity(self.store.clone(), path, PART_BYTES).with_max_concurrency(2);
            let copied = tokio::io::copy(&mut f, &mut w).await;
            let done = match copied {
                Ok(_) => w.shutdown().await,
                Err(e) => Err(e),
            };
            if let Err(e) = done {
                let _ = w.abort().await;
                return Err(BlobError::Io {
                    key: key.to_string(),
                    source: e,
                });
            }
            drop(f);
            let _ = tokio::fs::remove_file(src).await;
            Ok(len)
        })
    }

    fn local_path<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<LocalFile>> {
        Box::pin(async move {
            use tokio::io::AsyncWriteExt;
            let path = self.obj(key)?;
            let got = self
                .store
                .get_opts(&path, GetOptions::default())
                .await
                .map_err(|e| obj_err(key, e))?;
            let dst = LocalFile {
                path: self.scratch_path("download"),
                temporary: true,
            };
            let file = tokio::fs::File::create(&dst.path).await.map_err(io_err(key))?;
            let mut w = tokio::io::BufWriter::with_capacity(1 << 20, file);
            let mut stream = got.into_stream();
            while let Some(chunk) = stream.next().await {
                let chunk = chunk.map_err(|e| obj_err(key, e))?;
                w.write_all(&chunk).await.map_err(io_err(key))?;
            }
            w.flush().await.map_err(io_err(key))?;
            Ok(dst)
        })
    }

    fn kind(&self) -> &'static str {
        "s3"
    }

    fn open<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<BlobReader>> {
        Box::pin(async move {
            let path = self.obj(key)?;
            let got = self
                .store
                .get_opts(&path, GetOptions::default())
                .await
                .map_err(|e| obj_err(key, e))?;
            let len = got.meta.size;
            let stream = got.into_stream().map(|r| r.map_err(|e| io::Error::other(e.to_string()))).boxed();
            Ok(BlobReader { len, stream })
        })
    }

    fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, BlobResult<bool>> {
        Box::pin(async move {
            let path = self.obj(key)?;
            match self.store.get_opts(&path, GetOptions::new().with_head(true)).await {
                Ok(_) => Ok(true),
                Err(object_store::Error::NotFound { .. }) => Ok(false),
                Err(e) => Err(obj_err(key, e)),
            }
        })
    }

    fn delete_prefix<'a>(&'a self, prefix: &'a str) -> BoxFuture<'a, BlobResult<()>> {
        Box::pin(async move {
            let path = self.obj(prefix)?;
            // The object at the key itself (a single blob) and everything under it (a folder).
            let below = self.store.list(Some(&path)).map(|m| m.map(|m| m.location));
            let locations = futures::stream::once(futures::future::ready(Ok(path.clone()))).chain(below).boxed();
            let mut results = self.store.delete_stream(locations);
            while let Some(r) = results.next().await {
                match r {
                    Ok(_) | Err(object_store::Error::NotFound { .. }) => {}
                    Err(e) => return Err(obj_err(prefix, e)),
                }
            }
            Ok(())
        })
    }

    fn check_writable(&self) -> BoxFuture<'_, BlobResult<()>> {
        Box::pin(async move {
            let key = format!("_ready/{}", uuid::Uuid::new_v4().simple());
            let path = self.obj(&key)?;
            self.store
                .put_opts(&path, object_store::PutPayload::from_static(b"ok"), Default::default())
                .await
                .map_err(|e| obj_err(&key, e))?;
            let del = futures::stream::once(futures::future::ready(Ok(path))).boxed();
            let _ = self.store.delete_stream(del).collect::<Vec<_>>().await;
            Ok(())
        })
    }

    fn list_jobs(&self) -> BoxFuture<'_, BlobResult<Vec<(String, std::time::Duration)>>> {
        Box::pin(async move {
            let jobs = self.obj("jobs")?;
            let mut newest: std::collections::BTreeMap<String, i64> = Default::default();
            let mut listing = self.store.list(Some(&jobs));
            while let Some(m) = listing.next().await {
                let m = m.map_err(|e| obj_err("jobs/", e))?;
                let parts: Vec<_> = m.location.parts().collect();
                let skip = if self.prefix.is_empty() {
                    0
                } else {
                    self.prefix.split('/').count()
                };
                let Some(id) = parts.get(skip + 1).map(|p| p.as_ref().to_string()) else {
                    continue;
                };
                let ms = m.last_modified.timestamp_millis();
                let e = newest.entry(id).or_insert(ms);
                *e = (*e).max(ms);
            }
            let now = super::now_ms();
            Ok(newest
                .into_iter()
                .map(|(id, ms)| (id, std::time::Duration::from_millis((now - ms).max(0) as u64)))
                .collect())
        })
    }
}
