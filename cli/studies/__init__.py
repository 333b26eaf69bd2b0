"""`utsim study`: many runs (cases) of one scenario family over factors, each case a pure function of its parameters.

One module per concern, in the order a study goes through them:

    study_file.py   the TOML study file, read once into a frozen Study (errors name file, line and key)
    values.py       what a factor value or a generator argument may be (shared checks)
    scenarios.py    the study's scenario: a file, or a generator and its arguments
    factors.py      the factor registry: name -> how one value changes a case's scenario
    cases.py        the plan: every case, its resolved parameters, its id (a hash of them)
    processes.py    the `utsim run` processes in progress (own process groups, stopped on SIGINT/SIGTERM)
    metrics.py      a finished case's row: its summary.json and recording in numbers
    case_run.py     one case run in a folder and its row, the same code wherever it runs
    folder.py       the study's output folder: its identity, its tables written atomically
    stats.py        the mean and Student's t confidence interval of a sample
    aggregate.py    summary.csv: the cases grouped over their seeds
    running.py      a plan run into its folder: the cases still to run, tables, progress, interrupts
    local.py        the local runner: the cases on this machine, `jobs` at once
    cluster.py      the Dask runner: each case a task of a Dask distributed cluster (the client's side)
    worker.py       the Dask task: one case on a worker, its row (and files) back
"""
