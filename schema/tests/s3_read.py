"""Reads one version of a dataset straight from an S3 bucket, as a Python user would:
pyarrow.fs.S3FileSystem and polars.scan_parquet, with the standard AWS_* variables.
argv: bucket/prefix of the version, expected episodes, expected frames."""
import os, sys, json
import pyarrow.fs as pafs, pyarrow.parquet as pq, polars as pl

root, want_eps, want_frames = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
endpoint = os.environ["AWS_ENDPOINT_URL"]
fs = pafs.S3FileSystem(endpoint_override=endpoint, scheme="http", region="us-east-1",
                       access_key=os.environ["AWS_ACCESS_KEY_ID"], secret_key=os.environ["AWS_SECRET_ACCESS_KEY"])
manifest = json.loads(fs.open_input_file(f"{root}/manifest.json").read())
data = sorted(f["path"] for f in manifest["files"] if f["path"].startswith("data/"))
table = pq.read_table([f"{root}/{p}" for p in data], filesystem=fs)
assert table.num_rows == want_frames, (table.num_rows, want_frames)
episodes = pq.read_table(f"{root}/meta/episodes/chunk-000/file-000.parquet", filesystem=fs)
assert episodes.num_rows == want_eps, episodes.num_rows
storage = {"aws_endpoint_url": endpoint, "aws_access_key_id": os.environ["AWS_ACCESS_KEY_ID"],
           "aws_secret_access_key": os.environ["AWS_SECRET_ACCESS_KEY"], "aws_region": "us-east-1",
           "aws_allow_http": "true"}
lf = pl.scan_parquet(f"s3://{root}/data/*/*.parquet", storage_options=storage)
got = lf.select(pl.len(), pl.col("episode_index").n_unique()).collect()
assert got.row(0) == (want_frames, want_eps), got
print(f"S3-READ-OK {want_eps} episodes, {want_frames} frames")
