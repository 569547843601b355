/* The FMI 2.0 logger callback of cosim-harness.
 *
 * fmi2CallbackLogger is C-variadic (printf-style), which stable Rust cannot
 * define, so this shim formats the message and hands it to the Rust side,
 * rotorsim_log_message in src/fmu/raw.rs, which accepts NULL for every
 * string. (The `fmi` crate 0.8's own logger dereferences a NULL category,
 * which pythonfmu 0.7.0 FMUs pass: the host process crashes.)
 */
#include <stdarg.h>
#include <stdio.h>

extern void rotorsim_log_message(void *env, const char *instance, int status, const char *category,
                                 const char *message);

void rotorsim_fmi2_logger(void *env, const char *instance, int status, const char *category,
                          const char *message, ...) {
    char buf[8192];
    int n;
    va_list args;
    if (message == NULL) {
        rotorsim_log_message(env, instance, status, category, NULL);
        return;
    }
    va_start(args, message);
    n = vsnprintf(buf, sizeof buf, message, args);
    va_end(args);
    /* On an encoding error pass the format string itself; longer messages
       are cut at 8191 bytes. */
    rotorsim_log_message(env, instance, status, category, n < 0 ? message : buf);
}
