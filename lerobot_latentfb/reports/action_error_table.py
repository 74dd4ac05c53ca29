"""The table of where each model's held-out action error comes from (`evaluation.action_error`), shared by the
multi-task and FetchPush reports: each passes its own closed-loop column beside it."""

NOTE = (
    "MSE per action dimension in the policy's normalised units, over every held-out frame (the demo's state, no "
    "closed loop). executed: the shipped execution (LatentFB: one seeded draw of z ~ q(z|o)); z = μ(o): Algorithm 1 "
    "on the encoder mean; nearest skill: z = μ(o) and the component mean nearest the demo action (a perfect "
    "switcher); mixture mean: Σ_c p(δ=c|z) mean_c(z); switch agreement: the share of frames whose executed skill "
    "argmax p(δ|z) is the posterior's argmax q(δ|z,u). So z = μ(o) − nearest skill is what the switcher's choices "
    "cost, executed − z = μ(o) what sampling z costs."
)
SOURCES = ("executed", "mean_latent", "nearest_skill", "mixture_mean")  # the MSE columns, in order


def action_error_lines(errors: dict[str, dict[str, float]], closed_loop: dict[str, str],
                       closed_loop_label: str = "success at σ=0") -> list[str]:  # fmt: skip
    """Per model: its closed-loop number (`closed_loop`, formatted by the caller), then its held-out errors."""
    lines = [f"| model | {closed_loop_label} | executed | z = μ(o) | nearest skill | mixture mean | switch agreement |",
             "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, e in errors.items():
        cells = [f"{e[k]:.3f}" if k in e else "—" for k in SOURCES]
        agreement = f"{100 * e['switch_agreement']:.1f}" if "switch_agreement" in e else "—"
        lines.append(f"| {name} | {closed_loop[name]} | " + " | ".join(cells) + f" | {agreement} |")
    return [*lines, "", NOTE]
