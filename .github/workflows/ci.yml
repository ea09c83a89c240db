# CI for anyone who forks the suite: .ci/run (fresh venv from pyproject.toml, lint, the default tests, the
# heavy checks, the Ray executor).  Weekly, or on demand, it also re-tests every cached model with the current
# code (repro check --rerun: about an hour on two cores, most of it the MPC's runs).
name: ci

on:
  push:
  pull_request:
  schedule:
    - cron: "0 3 * * 1"
  workflow_dispatch:
    inputs:
      rerun:
        description: "Also re-test every cached model (repro check --rerun)"
        type: boolean
        default: false

jobs:
  ci:
    runs-on: ubuntu-22.04
    timeout-minutes: 240
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: .ci/run
        env:
          REPRO_CI_RERUN: ${{ (github.event_name == 'schedule' || inputs.rerun) && '1' || '0' }}
        run: bash .ci/run
