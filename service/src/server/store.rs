//! The server's state that survives a restart, in an embedded SQLite database
//! (`DATA_DIR/bodyschema.sqlite`, WAL mode): the robots served, every published calibration
//! estimate (the history users plot to see drift), the live sessions with their particle
//! clouds, the reachability maps and the learnt reaching maps. Each write is one transaction, so a kill at any moment
//! loses at most the update in flight. The schema is versioned and migrated on open.

use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use rusqlite::{Connection, OptionalExtension, params};

/// Migrations in order: the database is at version N when the first N have run.
const MIGRATIONS: [&str; 3] = [
    "
    CREATE TABLE robots (
        name TEXT PRIMARY KEY,
        description BLOB NOT NULL,          -- bodyschema.v1.RobotDescription (protobuf)
        first_served_s REAL NOT NULL,
        last_served_s REAL NOT NULL
    );
    CREATE TABLE estimates (
        id INTEGER PRIMARY KEY,
        robot TEXT NOT NULL,
        session_id TEXT NOT NULL,
        published_s REAL NOT NULL,          -- wall-clock time (Unix seconds)
        frame_timestamp_s REAL NOT NULL,    -- the frame's own timestamp
        frames INTEGER NOT NULL,
        frames_used INTEGER NOT NULL,
        estimate BLOB NOT NULL              -- bodyschema.v1.CalibrationEstimate (protobuf)
    );
    CREATE INDEX estimates_by_robot_time ON estimates (robot, published_s);
    CREATE TABLE sessions (
        id TEXT PRIMARY KEY,
        robot TEXT NOT NULL,
        request BLOB NOT NULL,              -- bodyschema.v1.CreateSessionRequest, defaults filled in
        filter_snapshot TEXT,               -- the particle filter's state (JSON, with its frame counts)
        last_frame_used INTEGER NOT NULL,
        last_timestamp_s REAL NOT NULL,
        updated_s REAL NOT NULL
    );
    CREATE TABLE maps (
        robot TEXT NOT NULL,
        arm TEXT NOT NULL,
        revision INTEGER NOT NULL,          -- +1 per update
        map TEXT NOT NULL,                  -- the map as `reach learn --map-out` writes it
        updated_s REAL NOT NULL,
        PRIMARY KEY (robot, arm)
    );
",
    "
    CREATE TABLE quarantine (
        id INTEGER PRIMARY KEY,
        kind TEXT NOT NULL,                 -- 'session', 'map' or (since version 3) 'learned_maps'
        key TEXT NOT NULL,                  -- the session id, or robot/arm
        reason TEXT NOT NULL,               -- why it did not load
        data BLOB NOT NULL,                 -- the row as it was: the request, or the map's JSON
        extra TEXT,                         -- a session's filter snapshot
        quarantined_s REAL NOT NULL
    );
",
    "
    CREATE TABLE learned_maps (
        robot TEXT NOT NULL,
        arm TEXT NOT NULL,
        revision INTEGER NOT NULL,          -- +1 per write
        maps TEXT NOT NULL,                 -- the Reaching service's SaveMaps JSON
        updated_s REAL NOT NULL,
        PRIMARY KEY (robot, arm)
    );
",
];

pub(crate) fn now_s() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

#[derive(Debug)]
pub(crate) struct Store {
    connection: Connection,
}

/// Where a session stands after a frame: its filter's state (frame counts included) and what
/// the filter does not hold.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SessionProgress {
    pub(crate) filter_snapshot: Option<String>,
    pub(crate) last_frame_used: bool,
    pub(crate) last_timestamp_s: f64,
}

/// A session as stored: its creation request and its progress.
#[derive(Debug)]
pub(crate) struct StoredSession {
    pub(crate) id: String,
    pub(crate) request: Vec<u8>,
    pub(crate) progress: SessionProgress,
}

/// An estimate published after a frame (protobuf bytes) with the counts it was made from.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Published<'a> {
    pub(crate) frames: u64,
    pub(crate) frames_used: u64,
    pub(crate) estimate: &'a [u8],
}

impl Store {
    /// Opens (or creates) the database in `data_dir` and migrates it to the current schema.
    pub(crate) fn open(data_dir: &Path) -> Result<Store> {
        let path = data_dir.join("bodyschema.sqlite");
        let connection = Connection::open(&path).with_context(|| format!("cannot open {}", path.display()))?;
        connection
            .execute_batch("PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;")
            .with_context(|| format!("{}: cannot switch to WAL", path.display()))?;
        connection.busy_timeout(std::time::Duration::from_secs(10))?;
        let mut store = Store { connection };
        store.migrate().with_context(|| format!("{}: schema migration", path.display()))?;
        Ok(store)
    }

    fn migrate(&mut self) -> Result<()> {
        let version: usize = self.connection.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        if version > MIGRATIONS.len() {
            bail!("the database has schema version {version}; this bodyschema knows up to {}", MIGRATIONS.len());
        }
        for (k, sql) in MIGRATIONS.iter().enumerate().skip(version) {
            let transaction = self.connection.transaction()?;
            transaction.execute_batch(sql)?;
            transaction.execute_batch(&format!("PRAGMA user_version = {}", k + 1))?;
            transaction.commit()?;
            tracing::info!(version = k + 1, "database schema migrated");
        }
        Ok(())
    }

    pub(crate) fn schema_version(&self) -> Result<usize> {
        Ok(self.connection.query_row("PRAGMA user_version", [], |r| r.get(0))?)
    }

    pub(crate) fn put_robot(&self, name: &str, description: &[u8]) -> Result<()> {
        let now = now_s();
        self.connection.execute(
            "INSERT INTO robots (name, description, first_served_s, last_served_s) VALUES (?1, ?2, ?3, ?3)
             ON CONFLICT (name) DO UPDATE SET description = ?2, last_served_s = ?3",
            params![name, description, now],
        )?;
        Ok(())
    }

    pub(crate) fn put_session(&self, id: &str, robot: &str, request: &[u8]) -> Result<()> {
        self.connection.execute(
            "INSERT INTO sessions (id, robot, request, last_frame_used, last_timestamp_s, updated_s)
             VALUES (?1, ?2, ?3, 0, 0, ?4)",
            params![id, robot, request, now_s()],
        )?;
        Ok(())
    }

    /// After a frame: the session's filter state and, when there is one, the published estimate,
    /// in one transaction.
    pub(crate) fn record_frame(
        &mut self,
        id: &str,
        robot: &str,
        progress: &SessionProgress,
        published: Option<Published<'_>>,
    ) -> Result<()> {
        let now = now_s();
        let transaction = self.connection.transaction()?;
        transaction.execute(
            "UPDATE sessions SET filter_snapshot = ?2, last_frame_used = ?3, last_timestamp_s = ?4, updated_s = ?5
             WHERE id = ?1",
            params![id, progress.filter_snapshot, progress.last_frame_used, progress.last_timestamp_s, now],
        )?;
        if let Some(p) = published {
            transaction.execute(
                "INSERT INTO estimates (robot, session_id, published_s, frame_timestamp_s, frames, frames_used, estimate)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                params![robot, id, now, progress.last_timestamp_s, p.frames as i64, p.frames_used as i64, p.estimate],
            )?;
        }
        transaction.commit()?;
        Ok(())
    }

    pub(crate) fn delete_session(&self, id: &str) -> Result<()> {
        self.connection.execute("DELETE FROM sessions WHERE id = ?1", params![id])?;
        Ok(())
    }

    /// The stored sessions, the most recently updated first.
    pub(crate) fn sessions(&self) -> Result<Vec<StoredSession>> {
        let mut statement = self.connection.prepare(
            "SELECT id, request, filter_snapshot, last_frame_used, last_timestamp_s FROM sessions
             ORDER BY updated_s DESC, id",
        )?;
        let rows = statement.query_map([], |r| {
            Ok(StoredSession {
                id: r.get(0)?,
                request: r.get(1)?,
                progress: SessionProgress {
                    filter_snapshot: r.get(2)?,
                    last_frame_used: r.get(3)?,
                    last_timestamp_s: r.get(4)?,
                },
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// Published estimates of `robot` with `from_s ≤ published_s ≤ to_s`, oldest first, at most
    /// `limit`: (published_s, estimate bytes).
    pub(crate) fn history(&self, robot: &str, from_s: f64, to_s: f64, limit: usize) -> Result<Vec<(f64, Vec<u8>)>> {
        let mut statement = self.connection.prepare(
            "SELECT published_s, estimate FROM estimates WHERE robot = ?1 AND published_s >= ?2 AND published_s <= ?3
             ORDER BY published_s, id LIMIT ?4",
        )?;
        let rows = statement.query_map(params![robot, from_s, to_s, limit as i64], |r| Ok((r.get(0)?, r.get(1)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    pub(crate) fn put_map(&self, robot: &str, arm: &str, map: &str) -> Result<()> {
        self.connection.execute(
            "INSERT INTO maps (robot, arm, revision, map, updated_s) VALUES (?1, ?2, 1, ?3, ?4)
             ON CONFLICT (robot, arm) DO UPDATE SET revision = revision + 1, map = ?3, updated_s = ?4",
            params![robot, arm, map, now_s()],
        )?;
        Ok(())
    }

    pub(crate) fn put_learned_maps(&self, robot: &str, arm: &str, maps: &str) -> Result<()> {
        self.connection.execute(
            "INSERT INTO learned_maps (robot, arm, revision, maps, updated_s) VALUES (?1, ?2, 1, ?3, ?4)
             ON CONFLICT (robot, arm) DO UPDATE SET revision = revision + 1, maps = ?3, updated_s = ?4",
            params![robot, arm, maps, now_s()],
        )?;
        Ok(())
    }

    /// The stored learnt reaching maps of `robot`'s `arm` and their revision.
    pub(crate) fn learned_maps(&self, robot: &str, arm: &str) -> Result<Option<(String, i64)>> {
        Ok(self
            .connection
            .query_row(
                "SELECT maps, revision FROM learned_maps WHERE robot = ?1 AND arm = ?2",
                params![robot, arm],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()?)
    }

    /// Moves the stored learnt maps of `robot`'s `arm` that do not load into the quarantine table.
    pub(crate) fn quarantine_learned_maps(&mut self, robot: &str, arm: &str, reason: &str) -> Result<()> {
        let transaction = self.connection.transaction()?;
        transaction.execute(
            "INSERT INTO quarantine (kind, key, reason, data, quarantined_s)
             SELECT 'learned_maps', robot || '/' || arm, ?3, maps, ?4 FROM learned_maps WHERE robot = ?1 AND arm = ?2",
            params![robot, arm, reason, now_s()],
        )?;
        transaction.execute("DELETE FROM learned_maps WHERE robot = ?1 AND arm = ?2", params![robot, arm])?;
        transaction.commit()?;
        Ok(())
    }

    /// Moves a stored session that does not load into the quarantine table, with `reason`.
    pub(crate) fn quarantine_session(&mut self, id: &str, reason: &str) -> Result<()> {
        let transaction = self.connection.transaction()?;
        transaction.execute(
            "INSERT INTO quarantine (kind, key, reason, data, extra, quarantined_s)
             SELECT 'session', id, ?2, request, filter_snapshot, ?3 FROM sessions WHERE id = ?1",
            params![id, reason, now_s()],
        )?;
        transaction.execute("DELETE FROM sessions WHERE id = ?1", params![id])?;
        transaction.commit()?;
        Ok(())
    }

    /// Moves the stored map of `robot`'s `arm` that does not load into the quarantine table.
    pub(crate) fn quarantine_map(&mut self, robot: &str, arm: &str, reason: &str) -> Result<()> {
        let transaction = self.connection.transaction()?;
        transaction.execute(
            "INSERT INTO quarantine (kind, key, reason, data, quarantined_s)
             SELECT 'map', robot || '/' || arm, ?3, map, ?4 FROM maps WHERE robot = ?1 AND arm = ?2",
            params![robot, arm, reason, now_s()],
        )?;
        transaction.execute("DELETE FROM maps WHERE robot = ?1 AND arm = ?2", params![robot, arm])?;
        transaction.commit()?;
        Ok(())
    }

    /// What was quarantined: (kind, key, reason), oldest first.
    #[cfg(test)]
    pub(crate) fn quarantined(&self) -> Result<Vec<(String, String, String)>> {
        let mut statement = self.connection.prepare("SELECT kind, key, reason FROM quarantine ORDER BY id")?;
        let rows = statement.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// The stored map of `robot`'s `arm` and its revision.
    pub(crate) fn map(&self, robot: &str, arm: &str) -> Result<Option<(String, i64)>> {
        Ok(self
            .connection
            .query_row("SELECT map, revision FROM maps WHERE robot = ?1 AND arm = ?2", params![robot, arm], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .optional()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_store_migrates_once_and_keeps_what_was_written() {
        let dir = tempfile::tempdir().expect("tempdir");
        {
            let mut store = Store::open(dir.path()).expect("open");
            assert_eq!(store.schema_version().expect("version"), MIGRATIONS.len());
            store.put_robot("icub-like", b"description").expect("robot");
            store.put_session("s1", "icub-like", b"request").expect("session");
            let progress =
                SessionProgress { filter_snapshot: Some("{}".into()), last_frame_used: true, last_timestamp_s: 0.3 };
            let published = Published { frames: 3, frames_used: 2, estimate: b"estimate" };
            store.record_frame("s1", "icub-like", &progress, Some(published)).expect("frame");
            store.put_map("icub-like", "right", "{\"map\":1}").expect("map");
            store.put_map("icub-like", "right", "{\"map\":2}").expect("map again");
        }
        let store = Store::open(dir.path()).expect("reopen");
        let sessions = store.sessions().expect("sessions");
        assert_eq!(sessions.len(), 1);
        assert_eq!(sessions[0].request, b"request");
        assert_eq!(
            sessions[0].progress,
            SessionProgress { filter_snapshot: Some("{}".into()), last_frame_used: true, last_timestamp_s: 0.3 }
        );
        let history = store.history("icub-like", 0.0, f64::MAX, 10).expect("history");
        assert_eq!(history.len(), 1);
        assert_eq!(history[0].1, b"estimate");
        assert!(store.history("other", 0.0, f64::MAX, 10).expect("history").is_empty());
        assert_eq!(store.map("icub-like", "right").expect("map"), Some(("{\"map\":2}".into(), 2)));
        let mut store = store;
        store.put_session("s2", "icub-like", b"broken").expect("session");
        store.quarantine_session("s2", "does not decode").expect("quarantine");
        store.quarantine_map("icub-like", "right", "not finite").expect("quarantine");
        assert_eq!(store.sessions().expect("sessions").len(), 1, "the quarantined session left the table");
        assert_eq!(store.map("icub-like", "right").expect("map"), None);
        let moved = store.quarantined().expect("quarantined");
        assert_eq!(moved[0], ("session".into(), "s2".into(), "does not decode".into()));
        assert_eq!(moved[1], ("map".into(), "icub-like/right".into(), "not finite".into()));
        store.put_learned_maps("icub-like", "right", "{\"maps\":1}").expect("learned");
        store.put_learned_maps("icub-like", "right", "{\"maps\":2}").expect("learned again");
        assert_eq!(store.learned_maps("icub-like", "right").expect("learned"), Some(("{\"maps\":2}".into(), 2)));
        store.quarantine_learned_maps("icub-like", "right", "version 9").expect("quarantine");
        assert_eq!(store.learned_maps("icub-like", "right").expect("learned"), None);
        assert_eq!(store.quarantined().expect("quarantined")[2].0, "learned_maps");
        store.delete_session("s1").expect("delete");
        assert!(store.sessions().expect("sessions").is_empty());
        // A database from a newer bodyschema is refused, not damaged.
        store.connection.execute_batch("PRAGMA user_version = 99").expect("bump");
        drop(store);
        assert!(Store::open(dir.path()).is_err());
    }
}
