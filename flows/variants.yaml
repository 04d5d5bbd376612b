# Benchmark variants: a name -> a list of `stage.field=value` overrides applied on top of the run
# config (`relags benchmark --variants NAME ...`; a group name expands to its members).
# The ablations follow the paper's Tab. 4 and ALGORITHMS.md §2 and §4.
variants:
  default: []
  mwp_off: ["prune.enabled=false"]
  rofa_off: ["lift.method=mean"]
  tau_lang_1: ["lift.tau_lang=1"]
  tau_lang_2: ["lift.tau_lang=2"]
  tau_lang_3: ["lift.tau_lang=3"]
  tau_lang_4: ["lift.tau_lang=4"]
  tau_contrib_5e-4: ["prune.tau_contrib=5e-4"]
  tau_contrib_5e-3: ["prune.tau_contrib=5e-3"]
  tau_contrib_5e-2: ["prune.tau_contrib=5e-2"]
  tau_contrib_5e-1: ["prune.tau_contrib=5e-1"]
groups:
  mwp: [default, mwp_off]
  rofa: [default, rofa_off]
  tau_lang: [tau_lang_1, tau_lang_2, tau_lang_3, tau_lang_4]
  tau_contrib: [mwp_off, tau_contrib_5e-4, tau_contrib_5e-3, tau_contrib_5e-2, tau_contrib_5e-1]
  ablations: [default, mwp_off, rofa_off, tau_lang_1, tau_lang_2, tau_lang_4, tau_contrib_5e-3, tau_contrib_5e-2, tau_contrib_5e-1]
