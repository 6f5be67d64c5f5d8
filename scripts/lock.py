"""Regenerate requirements.lock from requirements.in with pip's resolver (`make lock`).

pip freeze cannot be used: the ROS wheels carry nested metadata under other names
(`action_msgs` inside `ros-action-msgs`), which no index serves. pip's install report names
exactly the distributions the resolver picked.
"""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        report_path = Path(tmp) / 'report.json'
        subprocess.run(
            [sys.executable, '-m', 'pip', 'install', '--quiet', '--dry-run', '--ignore-installed',
             '--report', str(report_path), '-r', str(ROOT / 'requirements.in')],
            check=True,
        )
        report = json.loads(report_path.read_text())
    pins = sorted(
        (item['metadata']['name'].lower(), item['metadata']['version'].split('+')[0])
        for item in report['install']
    )
    lines = ['# Every package of the venv, pinned: generated from requirements.in by `make lock`.']
    lines += [f'{name}=={version}' for name, version in pins]
    (ROOT / 'requirements.lock').write_text('\n'.join(lines) + '\n')
    print(f'requirements.lock: {len(pins)} pins')
    return 0


if __name__ == '__main__':
    sys.exit(main())
