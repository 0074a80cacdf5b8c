"""The reward core must import without rclpy."""

import subprocess
import sys

CORE = ['reff_reward.scan_model', 'reff_reward.segmentation', 'reff_reward.graph',
        'reff_reward.effective_resistance', 'reff_reward.intrinsic_reward',
        'reff_reward.effective_resistance_reward', 'reff_reward.scan_trace']


def test_core_modules_do_not_import_rclpy():
    code = ('import sys\n'
            + ''.join(f'import {name}\n' for name in CORE)
            + "leaked = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy')\n"
            + 'assert not leaked, leaked\n'
            + "print('ok')\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'
