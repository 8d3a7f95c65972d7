# Sourced by the example scripts: puts lerobot-jiti's and LeRobot's commands on PATH. When they already are
# (an activated venv, the test suite), nothing changes; otherwise the project's cached venv is used, built on
# first use by .ci/venv.sh.
if ! command -v lerobot-jiti-report >/dev/null 2>&1; then
    PATH="$("$(dirname "${BASH_SOURCE[0]}")/../.ci/venv.sh")/bin:$PATH"
    export PATH
fi
