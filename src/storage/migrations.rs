//! The migrations of `migrations/sqlite` and `migrations/postgres`, built
//! into the binary and run through sqlx's `Migrator` at start-up.
//!
//! Read here with `include_str!` rather than by sqlx's `migrate!` macro,
//! which would bring sqlx's compile-time query machinery (a second build of
//! sqlx, its drivers, tokio and rustls for the compiler) into every build
//! for this one job. Each file is parsed as sqlx parses a migrations
//! folder (`<version>_<description>.sql`, `-- no-transaction`), so the
//! checksums stored by earlier builds still match; a test holds both to
//! sqlx's own reading of the folders.

use super::url::Backend;
use futures_util::future::BoxFuture;
use sqlx::SqlStr;
use sqlx::error::BoxDynError;
use sqlx::migrate::{MigrateError, Migration, MigrationSource, MigrationType, Migrator};
use std::borrow::Cow;

/// Every migration file of a backend, in order: its name and its text.
type Files = &'static [(&'static str, &'static str)];

macro_rules! files {
    ($dir:literal: $($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../migrations/", $dir, "/", $name)))),*]
    };
}

const SQLITE: Files = files!("sqlite":
    "0001_init.sql",
    "0002_session_frames.sql",
    "0003_audit_events.sql",
    "0004_session_leases.sql",
    "0005_servers.sql",
    "0006_erasure_and_retention.sql",
);

const POSTGRES: Files = files!("postgres":
    "0001_init.sql",
    "0002_session_frames.sql",
    "0003_audit_events.sql",
    "0004_session_leases.sql",
    "0005_servers.sql",
    "0006_erasure_and_retention.sql",
);

/// The migrator of `backend`'s migrations.
pub(super) async fn migrator(backend: Backend) -> Result<Migrator, MigrateError> {
    Migrator::new(Embedded(match backend {
        Backend::Sqlite => SQLITE,
        Backend::Postgres => POSTGRES,
    }))
    .await
}

#[derive(Debug)]
struct Embedded(Files);

impl MigrationSource<'static> for Embedded {
    fn resolve(self) -> BoxFuture<'static, Result<Vec<Migration>, BoxDynError>> {
        Box::pin(async move { self.0.iter().map(|&(n, sql)| migration(n, sql)).collect() })
    }
}

/// A migration file as sqlx reads one from a folder.
fn migration(name: &'static str, sql: &'static str) -> Result<Migration, BoxDynError> {
    let (version, rest) = name
        .split_once('_')
        .filter(|(_, rest)| rest.ends_with(".sql"))
        .ok_or_else(|| format!("migration {name}: not `<version>_<description>.sql`"))?;
    let version: i64 = version
        .parse()
        .map_err(|_| format!("migration {name}: the version is not an integer"))?;
    let migration_type = MigrationType::from_filename(rest);
    let description = rest
        .trim_end_matches(migration_type.suffix())
        .replace('_', " ");
    Ok(Migration::new(
        version,
        Cow::Owned(description),
        migration_type,
        SqlStr::from_static(sql),
        sql.starts_with("-- no-transaction"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The embedded migrations are sqlx's reading of the folders: the same
    /// files, versions, descriptions, checksums and transaction modes.
    #[tokio::test]
    async fn the_embedded_migrations_are_the_folders() {
        for (backend, dir) in [
            (Backend::Sqlite, "migrations/sqlite"),
            (Backend::Postgres, "migrations/postgres"),
        ] {
            let ours = migrator(backend).await.unwrap();
            let folder = Migrator::new(Path::new(env!("CARGO_MANIFEST_DIR")).join(dir))
                .await
                .unwrap();
            let key = |m: &Migration| {
                (
                    m.version,
                    m.description.to_string(),
                    m.checksum.to_vec(),
                    m.no_tx,
                    m.migration_type,
                )
            };
            let ours: Vec<_> = ours.iter().map(key).collect();
            let folder: Vec<_> = folder.iter().map(key).collect();
            assert!(!ours.is_empty());
            assert_eq!(
                ours, folder,
                "{dir}: add new files to storage/migrations.rs"
            );
        }
    }

    #[test]
    fn a_misnamed_file_is_an_error() {
        assert!(migration("init.sql", "").is_err());
        assert!(migration("x_init.sql", "").is_err());
        assert!(migration("0001_init.txt", "").is_err());
    }

    /// 0006 rebuilds SQLite's audit table to let it take `delete`: the
    /// rows written before stay, and so do the triggers that make it
    /// append-only.
    #[tokio::test]
    async fn the_audit_log_keeps_its_rows_and_triggers_through_its_rebuild() {
        sqlx::any::install_default_drivers();
        let pool = sqlx::any::AnyPoolOptions::new()
            .max_connections(1)
            .connect("sqlite::memory:")
            .await
            .unwrap();
        let before = SQLITE
            .iter()
            .position(|(n, _)| n.starts_with("0006"))
            .unwrap();
        Migrator::new(Embedded(&SQLITE[..before]))
            .await
            .unwrap()
            .run(&pool)
            .await
            .unwrap();
        let row = |id: &str, action: &str| {
            format!(
                "INSERT INTO audit_events VALUES ('c', '{id}', 1, 'token', 'u', '', 'GetSession', '{action}', 'p', '', '', 0, '')"
            )
        };
        sqlx::query(sqlx::AssertSqlSafe(row("e1", "read")))
            .execute(&pool)
            .await
            .unwrap();
        assert!(
            sqlx::query(sqlx::AssertSqlSafe(row("e0", "delete")))
                .execute(&pool)
                .await
                .is_err(),
            "no delete action before 0006"
        );
        Migrator::new(Embedded(SQLITE))
            .await
            .unwrap()
            .run(&pool)
            .await
            .unwrap();
        sqlx::query(sqlx::AssertSqlSafe(row("e2", "delete")))
            .execute(&pool)
            .await
            .unwrap();
        let ids: Vec<String> =
            sqlx::query_scalar("SELECT event_id FROM audit_events ORDER BY event_id")
                .fetch_all(&pool)
                .await
                .unwrap();
        assert_eq!(ids, ["e1", "e2"]);
        for sql in [
            "DELETE FROM audit_events",
            "UPDATE audit_events SET reason = 'x'",
        ] {
            let e = sqlx::query(sql).execute(&pool).await.unwrap_err();
            assert!(e.to_string().contains("append-only"), "{sql}: {e}");
        }
    }
}
