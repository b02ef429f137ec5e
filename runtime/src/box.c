#include "box.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

bool ft_parse_box(const char *s, double box[4])
{
    bool commas = strchr(s, ',') != NULL;
    const char *p = s;
    for (int i = 0; i < 4; i++) {
        const char *q = p;
        while (isspace((unsigned char)*q)) q++;
        if (i > 0) {
            if (commas) {
                if (*q != ',') return false;
                q++;
                while (isspace((unsigned char)*q)) q++;
            } else if (q == p) {
                return false; /* "1-2": no separator */
            }
        }
        if (!*q || isspace((unsigned char)*q)) return false;
        char *end;
        errno = 0;
        box[i] = strtod(q, &end);
        if (end == q || errno == ERANGE || !isfinite(box[i])) return false;
        p = end;
    }
    while (isspace((unsigned char)*p)) p++;
    return *p == '\0';
}
