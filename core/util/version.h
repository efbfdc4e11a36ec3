// Build identity of PersonaGest Serve.
#ifndef PERSONA_CORE_UTIL_VERSION_H_
#define PERSONA_CORE_UTIL_VERSION_H_

namespace persona {

// Semantic version of this build, from CMakeLists.txt's project().
const char* Version();

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_VERSION_H_
