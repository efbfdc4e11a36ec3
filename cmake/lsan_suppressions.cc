// Compiled into every executable of an ASan build (PERSONA_SANITIZE=address):
// LeakSanitizer's built-in suppressions. Only third-party process-lifetime
// caches belong here, never our own allocations.
//
// fontconfig: cairo's toy font API (core/train/plots.cc) loads the font
// configuration and caches font patterns for the life of the process.
extern "C" const char* __lsan_default_suppressions() { return "leak:libfontconfig.so\n"; }
