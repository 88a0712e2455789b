/* Shared by fmu_loader.c and fmu_python.c (the native loader of a stretcher-fmi FMU). */
#ifndef SFMI_FMU_LOADER_H
#define SFMI_FMU_LOADER_H
#include "fmi2Functions.h"

/* One message through the host's logger (stderr without one). */
void sfmi_log(const fmi2CallbackFunctions* cb, fmi2String instance, fmi2Status status,
              const char* fmt, ...) __attribute__((format(printf, 4, 5)));

/* Find, load and start a Python for this FMU unless the process runs one (fmu_python.c).
   1 = ready; 0 = not, with one message logged. */
int sfmi_start_python(const fmi2CallbackFunctions* cb, fmi2String instance, int logging_on);
#endif
