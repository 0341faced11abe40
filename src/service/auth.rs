//! API keys: bearer tokens, each with a name (the *owner* of the jobs it creates), per-key
//! limits, and an admin flag.
//!
//! Keys come from `MESHMEND_API_KEYS` (`name:TOKEN[,name:TOKEN…]`) and/or the file named by
//! `MESHMEND_API_KEYS_FILE` (one `name:TOKEN` a line, `#` comments). An entry may carry limits
//! after the token: `name:TOKEN:active=4:upload=104857600` (most jobs queued or running at
//! once; largest upload in bytes). A key is an admin (sees and cancels every job) when its
//! name is `admin` or is listed in `MESHMEND_ADMIN_KEYS`.
//!
//! Tokens are never kept: only their SHA-256, and a presented token is hashed and compared
//! with every key's hash in constant time (no early exit, so timing does not tell which
//! prefix matched or which key exists).

use sha2::{Digest, Sha256};

/// Who is calling, as the handlers see it (an extension set by the auth middleware).
#[derive(Clone, Debug)]
pub struct Caller {
    /// The key's name; `anonymous` when no keys are configured.
    pub name: String,
    /// Sees every job.
    pub admin: bool,
    /// Most jobs queued or running at once (0: no limit).
    pub max_active: u64,
    /// Largest upload (bytes) for this key; `None`: the server's limit.
    pub max_upload: Option<u64>,
}

impl Caller {
    /// The caller when authentication is off: everyone is `anonymous` and sees everything.
    pub fn anonymous(max_active: u64) -> Caller {
        Caller {
            name: ANONYMOUS.into(),
            admin: true,
            max_active,
            max_upload: None,
        }
    }

    /// Whether this caller may see the job of `owner`.
    pub fn may_see(&self, owner: &str) -> bool {
        self.admin || self.name == owner
    }
}

/// Owner of the jobs created while no keys are configured.
pub const ANONYMOUS: &str = "anonymous";

struct Key {
    hash: [u8; 32],
    caller: Caller,
}

/// The configured keys (possibly none: authentication off).
pub struct Keys {
    keys: Vec<Key>,
}

impl std::fmt::Debug for Keys {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.keys.iter().map(|k| k.caller.name.as_str()).collect();
        f.debug_struct("Keys").field("names", &names).finish()
    }
}

fn sha256(token: &str) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(token.as_bytes());
    h.finalize().into()
}

/// Compares two digests without a data-dependent branch or early exit.
fn ct_eq(a: &[u8; 32], b: &[u8; 32]) -> bool {
    let mut diff = 0u8;
    for i in 0..32 {
        diff |= a[i] ^ b[i];
    }
    // black_box keeps the optimizer from turning the fold into an early-exit comparison.
    std::hint::black_box(diff) == 0
}

fn parse_size(s: &str) -> Option<u64> {
    let s = s.trim().to_ascii_lowercase();
    let (num, mult) = match s.chars().last() {
        Some('k') => (&s[..s.len() - 1], 1u64 << 10),
        Some('m') => (&s[..s.len() - 1], 1 << 20),
        Some('g') => (&s[..s.len() - 1], 1 << 30),
        _ => (&s[..], 1),
    };
    num.parse::<u64>().ok().and_then(|n| n.checked_mul(mult))
}

impl Keys {
    pub fn none() -> Keys {
        Keys { keys: Vec::new() }
    }

    /// Parses the keys from the variable's text and/or the file's; `admins` are extra admin
    /// names; `default_active` is the active-job limit of entries that do not set one.
    pub fn parse(env: Option<&str>, file: Option<&str>, admins: &[String], default_active: u64) -> Result<Keys, String> {
        let mut keys: Vec<Key> = Vec::new();
        let env_entries = env.unwrap_or("").split(',').map(|e| ("MESHMEND_API_KEYS", e));
        let file_entries = file.unwrap_or("").lines().map(|e| ("MESHMEND_API_KEYS_FILE", e));
        for (source, entry) in env_entries.chain(file_entries) {
            let entry = entry.trim();
            if entry.is_empty() || entry.starts_with('#') {
                continue;
            }
            let mut parts = entry.split(':');
            let name = parts.next().unwrap_or("").trim();
            let token = parts.next().unwrap_or("").trim();
            if name.is_empty() || token.is_empty() {
                return Err(format!(
                    "{source}: an entry is not `name:TOKEN` (entry starting `{}`)",
                    name.chars().take(20).collect::<String>()
                ));
            }
            if !name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')) || name.len() > 64 {
                return Err(format!("{source}: key name `{name}`: use up to 64 letters, digits, `-`, `_`, `.`"));
            }
            if token.len() < 16 {
                return Err(format!("{source}: the token of key `{name}` is shorter than 16 characters"));
            }
            if name == ANONYMOUS {
                return Err(format!("{source}: `{ANONYMOUS}` is reserved (the owner of jobs made with no keys)"));
            }
            let mut caller = Caller {
                name: name.to_string(),
                admin: name == "admin" || admins.iter().any(|a| a == name),
                max_active: default_active,
                max_upload: None,
            };
            for opt in parts {
                let (k, v) = opt.split_once('=').unwrap_or((opt, ""));
                match k.trim() {
                    "active" => {
                        caller.max_active = v
                            .trim()
                            .parse()
                            .map_err(|_| format!("{source}: key `{name}`: `active={v}` is not a count"))?
                    }
                    "upload" => {
                        caller.max_upload =
                            Some(parse_size(v).ok_or_else(|| format!("{source}: key `{name}`: `upload={v}` is not a size"))?)
                    }
                    other => {
                        return Err(format!(
                            "{source}: key `{name}`: unknown option `{other}` (use active=N, upload=BYTES)"
                        ));
                    }
                }
            }
            if keys.iter().any(|k| k.caller.name == name) {
                return Err(format!("{source}: key name `{name}` appears twice"));
            }
            let hash = sha256(token);
            if keys.iter().any(|k| ct_eq(&k.hash, &hash)) {
                return Err(format!("{source}: key `{name}` has the same token as another key"));
            }
            keys.push(Key { hash, caller });
        }
        for a in admins {
            if !keys.iter().any(|k| &k.caller.name == a) {
                return Err(format!("MESHMEND_ADMIN_KEYS names `{a}`, which is not a configured key"));
            }
        }
        Ok(Keys { keys })
    }

    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    pub fn names(&self) -> Vec<String> {
        self.keys
            .iter()
            .map(|k| format!("{}{}", k.caller.name, if k.caller.admin { " (admin)" } else { "" }))
            .collect()
    }

    /// The caller whose token this is. Every key is compared (constant time per key, no
    /// early exit).
    pub fn verify(&self, token: &str) -> Option<Caller> {
        let h = sha256(token);
        let mut found: Option<&Key> = None;
        for k in &self.keys {
            if ct_eq(&k.hash, &h) {
                found = Some(k);
            }
        }
        found.map(|k| k.caller.clone())
    }
}
