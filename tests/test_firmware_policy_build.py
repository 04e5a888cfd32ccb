"""ST3M_WITH_POLICY: the core builds against an exported policy header and uses it."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from st3m.firmware.cflags import core_cflags
from st3m.firmware.config_header import HEADER_PATH, generated_args
from st3m.paths import FIRMWARE_DIR

SRC = FIRMWARE_DIR / "lib" / "st3m_core" / "src"
WARN = list(core_cflags())  # the core's flags (firmware/flags.mk)

POLICY_H = """
#ifndef POLICY_H
#define POLICY_H
#define ST3M_POLICY_OBS_DIM 3
static inline void st3m_policy_forward(const float *obs, float *act)
{
    act[0] = 0.55f; act[1] = 0.56f; act[2] = obs[0]; act[3] = 0.1f; act[4] = -0.1f;
}
#endif
"""

MAIN_C = r"""
#include <stdio.h>
#include <string.h>
#include "st3m_fw.h"
static size_t obs3(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx)
{
    (void)ctx; (void)cap;
    obs[0] = in->hover_throttle; obs[1] = 0.0f; obs[2] = 0.0f;
    return 3u;
}
int main(void)
{
    st3m_fw_t fw; st3m_fw_config_t c; st3m_fw_outputs_t o; st3m_msg_t m;
    uint8_t fr[64]; size_t n; uint32_t t = 0; int i;
    float f[3] = {0.0f, 0.0f, -9.80665f}, w[3] = {0.0f, 0.0f, 0.0f};
    st3m_fw_default_config(&c);
    c.policy_fallback = 1u;
    if (!st3m_fw_init(&fw, &c, t)) return 2;
    if (fw.policy_fn == NULL) return 3;          /* set by ST3M_WITH_POLICY */
    st3m_fw_set_policy(&fw, obs3, fw.policy_fn, NULL);
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    for (i = 0; i < 30; ++i) {
        t += 1000u; st3m_fw_imu_sample(&fw, f, w, t);
        n = st3m_encode(&m, fr, sizeof fr); st3m_fw_rx(&fw, fr, n, t);
        st3m_fw_update(&fw, t, &o);
    }
    m.type = ST3M_MSG_ARM; m.u.arm.arm = 1u;
    n = st3m_encode(&m, fr, sizeof fr); st3m_fw_rx(&fw, fr, n, t);
    for (i = 0; i < 150; ++i) {
        t += 1000u; st3m_fw_imu_sample(&fw, f, w, t); st3m_fw_update(&fw, t, &o);
    }
    printf("%d %.4f %.4f %.4f %.4f\n", o.state, (double)o.throttle[0], (double)o.throttle[1],
           (double)o.throttle[2], (double)o.tilt[0]);
    return 0;
}
"""


def _build_and_run(tmp_path, policy_h: str, main_c: str) -> list[str]:
    """Build the core with ST3M_WITH_POLICY, the given policy header and main; run it; its printed fields."""
    (tmp_path / "st3m_policy.h").write_text(policy_h)
    (tmp_path / "main.c").write_text(main_c)
    exe = tmp_path / "withpolicy"
    srcs = sorted(str(p) for p in SRC.glob("*.c"))
    cmd = ["cc", *WARN, "-O1", "-DST3M_WITH_POLICY", f"-I{tmp_path}", f"-I{SRC}", "-o", str(exe),
           str(tmp_path / "main.c"), *srcs, "-lm"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    return run.stdout.split()


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_core_builds_and_flies_with_policy_header(tmp_path):
    state, t1, t2, t3, mu = _build_and_run(tmp_path, POLICY_H, MAIN_C)
    assert int(state) == 2  # FAILSAFE_HOLD, flown by the policy
    assert (float(t1), float(t2), float(mu)) == (0.55, 0.56, 0.1)
    hover, _ = generated_args(HEADER_PATH.read_text(encoding="utf-8"))
    assert float(t3) == pytest.approx(hover, abs=1e-4)  # obs[0] = hover throttle of the default vehicle


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="needs arm-none-eabi-gcc")
def test_core_cross_compiles_with_policy_header(tmp_path):
    (tmp_path / "st3m_policy.h").write_text(POLICY_H)
    src = SRC / "st3m_fw.c"
    cmd = ["arm-none-eabi-gcc", *WARN, "-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard",
           "-mthumb", "-O2", "-DST3M_WITH_POLICY", f"-I{tmp_path}", f"-I{SRC}", "-c",
           "-o", str(tmp_path / "fw.o"), str(src)]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


POLICY20_H = """
#ifndef POLICY_H
#define POLICY_H
#define ST3M_POLICY_OBS_DIM 20
static inline void st3m_policy_forward(const float *obs, float *act)
{
    act[0] = 0.5f + 0.1f * obs[5];  /* R[2][2]: 1 when level */
    act[1] = 0.5f + 0.1f * obs[9];  /* roll rate (0) */
    act[2] = 0.5f + 0.1f * obs[15]; /* S_prev[0]: the previous throttle_1, as an action */
    act[3] = 0.1f; act[4] = -0.1f;
}
#endif
"""


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_default_observation_builder_is_st3m_obs(tmp_path):
    """A 20-input policy gets st3m_obs_fw_fn by default: attitude from the AHRS, S_prev = its own output."""
    main = MAIN_C.replace(
        "st3m_fw_set_policy(&fw, obs3, fw.policy_fn, NULL);", "if (fw.obs_fn == NULL) return 4;"
    )
    main = main[: main.index("static size_t obs3")] + main[main.index("int main(void)") :]
    state, t1, t2, t3, mu = (float(v) for v in _build_and_run(tmp_path, POLICY20_H, main))
    assert state == 2  # FAILSAFE_HOLD, flown by the policy
    assert t1 == pytest.approx(0.6, abs=1e-4)  # level: R[2][2] = 1
    assert t2 == pytest.approx(0.5, abs=1e-6) and mu == pytest.approx(0.1)
    # fixed point of t3 = 0.5 + 0.1 * (2 * t1_prev - 1) with t1_prev = 0.6 (its own last output)
    assert t3 == pytest.approx(0.52, abs=1e-4)
