#!/usr/bin/env bash
# Installs the pinned Python dependencies of cmrtrack into the current Python environment.
set -euo pipefail
cd "$(dirname "$0")"
python -m pip install -r requirements.txt
python tracking/create_default_local_file.py --workspace_dir . --data_dir ./data --save_dir ./output
