"""An ensemble over random initial phases (the statistics behind Figs. 3 and 5).

    python examples/ensemble.py [OUT_DIR]

Runs 4 samples of a periodic ring of N_c = 10 flagella, each until its time delays have
converged (or t = 60), on 2 local worker processes, into OUT_DIR/ens/ (manifest
ensemble.json, one netCDF file per sample in samples/, summary.csv). Running it again resumes:
finished samples are skipped. The summary comes back as a pandas DataFrame and as an xarray
Dataset with dims (bc, n_flagella, sample). Takes about 20 s on 2 cores.

For a Dask cluster pass scheduler="tcp://HOST:8786" to run_ensemble instead of workers.
Worker processes are started with "spawn" and import this file again: keep the work under
``if __name__ == "__main__"``.
"""

from __future__ import annotations

from _common import output_dir
from metachron.ensemble import EnsembleSpec, run_ensemble, summary_dataset


def main() -> None:
    out = output_dir("ensemble")
    spec = EnsembleSpec(
        n_flagella=(10,), bcs=("periodic",), samples=4, master_seed=1, t_max=60.0
    )
    result = run_ensemble(spec, out / "ens", workers=2, progress=False)
    print(
        f"{result.computed} computed, {result.skipped} skipped, {result.failed} failed "
        f"in {result.wall_seconds:.1f} s"
    )
    frame = result.summary  # pandas.DataFrame, one row per sample
    columns = ["n_flagella", "bc", "sample", "state", "omega", "tau_s", "converged", "t_converged"]
    print(frame[columns].to_string(index=False))

    summary = summary_dataset(frame)  # xarray.Dataset, dims (bc, n_flagella, sample)
    share = (summary["state"] == "metachronal").mean("sample")
    print("share of metachronal waves per N_c:", share.sel(bc="periodic").values)
    summary.to_netcdf(out / "summary.nc")

    again = run_ensemble(spec, out / "ens", workers=2, progress=False)  # resumes
    print(f"rerun: {again.computed} computed, {again.skipped} skipped")


if __name__ == "__main__":
    main()
