"""``latent-prompt``: ViPILA's protocol, pi(a | features(o_t), proprio, z_t), z from a prompt demonstration.

z_t = E(p_t, p_min(t+k, T-1)) is the latent action the frozen encoder infers between frames of a
*prompt* video. In training the prompt is the demonstration itself, seen from the prompt view
(exo); at evaluation it is an expert demonstration of the same task instance, seen from the same
view or from another one (ego), as in the ViPILA paper's Table 3: a viewpoint-invariant latent
keeps working when the prompt comes from a camera the policy never saw prompts from.

The policy itself is the BC MLP with z as an extra input.
"""

from __future__ import annotations

from mvbench.evaluation.policies.bc import BCPolicy


class LatentPromptPolicy(BCPolicy):
    name = "latent-prompt"
    code_version = 1
    needs_prompts = True
