/* status.c - status code strings and the pvr_err helper. */
#include <stdarg.h>
#include <stdio.h>
#include "pvr/status.h"

#define PVR_STATUS_TEXT_(name, text) text,
#define PVR_STATUS_NAME_(name, text) #name,
static const char *const status_text[] = {PVR_STATUS_LIST(PVR_STATUS_TEXT_)};
static const char *const status_name[] = {PVR_STATUS_LIST(PVR_STATUS_NAME_)};

const char *pvr_strerror(pvr_status s)
{
    if ((int)s < 0 || (int)s >= PVR_STATUS_COUNT_)
        return "unknown pvr status";
    return status_text[s];
}

const char *pvr_status_name(pvr_status s)
{
    if ((int)s < 0 || (int)s >= PVR_STATUS_COUNT_)
        return "PVR_UNKNOWN";
    return status_name[s];
}

pvr_status pvr_err_set(pvr_err *err, pvr_status s, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->msg, sizeof err->msg, fmt, ap);
        va_end(ap);
    }
    return s;
}
