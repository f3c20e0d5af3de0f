//! Section 4.4: necessity of the robustness condition (under construction).
