"""A fleet on disk: commuters, plans and results, sharded so that no folder holds more
than ``SHARD_SIZE`` entries, with Parquet tables that answer queries without opening bags.

    DIR/fleet.parquet                      the manifest: one row per commuter (SYNTHETIC)
    DIR/commuters/<shard>/<id>/            trip bags + scenario.yaml of one commuter
    DIR/plans/<shard>/<id>/<method>/       plan bags (phev_core.plan)
    DIR/plans/index.parquet                commuter, method, status, reason, cost, solve time, size
    DIR/results/runs.parquet, commuters.parquet    fleet_eval's results
"""

from pathlib import Path

from phev_planner.plan_store import SHARD_SIZE, commuter_dir, plan_dir, shard

__all__ = ["SHARD_SIZE", "commuter_dir", "plan_dir", "shard", "MANIFEST", "PLAN_INDEX", "write_table", "read_table"]

MANIFEST = 'fleet.parquet'
PLAN_INDEX = Path('plans') / 'index.parquet'


def write_table(rows, path, schema_names):
    """Rows (dicts) as a Parquet file, written to a temporary name and renamed (a reader
    never sees half a table)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = {name: [row.get(name) for row in rows] for name in schema_names}
    temporary = path.with_suffix('.parquet.tmp')
    pq.write_table(pa.table(columns), temporary)
    temporary.replace(path)


def read_table(path):
    """A Parquet file as a list of dicts ([] if it does not exist); a file that is not a
    readable table (cut short, empty, another format) is an InputError naming it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from phev_core.errors import InputError

    path = Path(path)
    if not path.exists():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, 'file', str(path), f"is not a readable Parquet table ({str(error).splitlines()[0]}); "
                                                  "written by a run that was cut short? Run the command that "
                                                  "writes it again") from None
