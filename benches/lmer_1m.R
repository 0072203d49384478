# R's lmer on the mixed-model benchmark's data, timed, beside
# `cargo bench --bench analysis -- lmm/analyze_1m_2000x500`.
#
# Reads the trial file that benchmark writes (default
# target/tmp/analysis-bench-1m.csv: 2,000 subjects x 500 layouts, about
# 970,000 hits), fits
#   rt_s ~ condition + (1 | subject) + (1 | layout)
# by REML with condition in contr.sum coding over Original, Blurry,
# Blurrier, Sharp, Sharper (texsearch's order), and prints the wall-clock
# time of the lmer call, its fixed effects and its standard deviations.
# With a second argument, a texsearch report.json of the same file
# (`texsearch analyze FILE --model lmm`), it prints the largest difference
# from texsearch's estimates and SDs, relative to each value, and lme4's
# REML criterion at both fits' θ (which of the two is nearer the optimum).
#
# Run from the repository root:
#   Rscript benches/lmer_1m.R [trials.csv] [report.json]

suppressPackageStartupMessages(library(lme4))
args <- commandArgs(trailingOnly = TRUE)
path <- if (length(args) >= 1) args[1] else "target/tmp/analysis-bench-1m.csv"
d <- read.csv(path)
d <- d[d$hit == 1, ]
d$condition <- factor(d$condition,
                      levels = c("Original", "Blurry", "Blurrier", "Sharp", "Sharper"))
d$subject <- factor(d$subject)
d$layout <- factor(d$layout)
contrasts(d$condition) <- contr.sum(5)
cat(sprintf("%d trials, %d subjects, %d layouts\n",
            nrow(d), nlevels(d$subject), nlevels(d$layout)))
# The optimiser's tolerances as tight as the test fixtures' (see
# tests/fixtures/lmm/make-fixtures.R), so both land on the optimum itself.
ctrl <- lmerControl(optimizer = "nloptwrap",
                    optCtrl = list(xtol_rel = 1e-12, ftol_rel = 1e-15, ftol_abs = 1e-15,
                                   xtol_abs = 1e-13, maxeval = 100000))
timed <- function(control) {
  t <- system.time(m <- lmer(rt_s ~ condition + (1 | subject) + (1 | layout),
                             data = d, REML = TRUE, control = control))
  list(model = m, wall = t[["elapsed"]])
}
default <- timed(lmerControl())
cat(sprintf("lmer (default control): %.2f s wall clock\n", default$wall))
tight <- timed(ctrl)
cat(sprintf("lmer (tight tolerances): %.2f s wall clock\n", tight$wall))
m <- tight$model
fe <- fixef(m)
vc <- as.data.frame(VarCorr(m))
sds <- setNames(vc$sdcor, vc$grp)
cat(sprintf("lme4 %s, R %s\n", packageVersion("lme4"), getRversion()))
print(fe, digits = 12)
print(sds, digits = 12)

if (length(args) >= 2) {
  suppressPackageStartupMessages(library(jsonlite))
  r <- fromJSON(args[2])$lmm
  ours_fe <- setNames(r$fixed$estimate, r$fixed$term)
  ours_sd <- setNames(r$variance$sd, r$variance$group)
  rel <- function(a, b) max(abs(a - b) / pmax(abs(b), 1e-300))
  cat(sprintf("largest relative difference, fixed effects: %.2e\n",
              rel(ours_fe[names(fe)], fe)))
  cat(sprintf("largest relative difference, SDs: %.2e\n",
              rel(ours_sd[c("subject", "layout", "Residual")],
                  sds[c("subject", "layout", "Residual")])))
  # lme4 orders the terms by their number of levels: subject, then layout.
  sigma <- ours_sd[["Residual"]]
  ours_theta <- c(ours_sd[["subject"]], ours_sd[["layout"]]) / sigma
  dev <- lmer(rt_s ~ condition + (1 | subject) + (1 | layout), data = d, REML = TRUE,
              devFunOnly = TRUE)
  cat(sprintf("REML criterion at lme4's theta (%.10f, %.10f): %.8f\n",
              getME(m, "theta")[1], getME(m, "theta")[2], dev(getME(m, "theta"))))
  cat(sprintf("REML criterion at texsearch's theta (%.10f, %.10f): %.8f\n",
              ours_theta[1], ours_theta[2], dev(ours_theta)))
  cat(sprintf("texsearch's own REML criterion: %.8f\n", r$reml_criterion))
}
