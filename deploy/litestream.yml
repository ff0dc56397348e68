# Litestream (litestream.io, v0.3): continuous replication of dynamemd's database to a replica,
# for a machine that is lost with its disk. Run it beside the daemon, as the same user, on the
# same database path as deploy/systemd/dynamemd.service's --db:
#
#   litestream replicate -config /etc/dynamem/litestream.yml
#
# and restore onto a machine where dynamemd is stopped (the database must not exist there):
#
#   litestream restore -config /etc/dynamem/litestream.yml /var/lib/dynamem/dynamem.db
#   dynamemd --db /var/lib/dynamem/dynamem.db ...
#
# What dynamemd's SQLite settings give Litestream (server/store/): WAL mode (set at every open),
# a busy_timeout of 30 s on each connection (Litestream takes short write locks when it
# checkpoints; its docs ask for at least 5 s), and only SQLite's own PASSIVE autocheckpoints,
# never a wal_checkpoint(TRUNCATE) of its own that would race Litestream's. Litestream copies
# each WAL frame after it is committed: a transition acknowledged to a client (committed, and
# with --durability full also synced) is on the replica within about sync-interval +
# monitor-interval; losing the machine loses at most that much (docs/reliability.md). A crash of
# dynamemd alone loses nothing: Litestream ships what the daemon left in the WAL.
dbs:
  - path: /var/lib/dynamem/dynamem.db
    # How often Litestream looks at the WAL for new frames (default 1s).
    monitor-interval: 1s
    replicas:
      # A folder on another disk (an NFS mount, a second drive). For an object store, use
      # `type: s3` with `bucket:` and `path:` (credentials from the environment:
      # LITESTREAM_ACCESS_KEY_ID, LITESTREAM_SECRET_ACCESS_KEY), see litestream.io/reference.
      - type: file
        path: /srv/dynamem-replica
        # How often new WAL frames are shipped: the most a lost machine costs (default 1s).
        sync-interval: 1s
        # A full snapshot every day; older snapshots and their WAL segments go after a week.
        snapshot-interval: 24h
        retention: 168h
