// The exit statuses of every shearstudy command (docs/exit-status.md; `shearstudy --help` repeats them): the study
// commands, the analyses, refine, merge, serve, simulate and snapshot return one of these and no other number.
#pragma once

namespace shearstudy::exit_status {

inline constexpr int ok = 0;             // success: every run finished (done or not_converged), the analysis
                                         // printed, refine's target met
inline constexpr int failures = 1;       // work was done and some of it failed: a run, the store mid-work, a
                                         // simulation; refine did not meet its target
inline constexpr int usage = 2;          // bad input, nothing done: bad arguments, an invalid study, an unusable
                                         // store, a changed base, another writer at work
inline constexpr int interrupted = 130;  // stopped by a signal; the same command continues

}  // namespace shearstudy::exit_status
