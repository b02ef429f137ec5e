#include "frame_layout.h"

int ft_p2pro_fits(int is_yuyv, int width, int height)
{
    return is_yuyv && width > 0 && height > 0 && height % 2 == 0;
}

void ft_p2pro_unpack(const uint8_t *yuyv, size_t bytesperline, int width, int height, uint16_t *out)
{
    const int half = height / 2;
    for (int y = 0; y < half; y++) {
        const uint8_t *row = yuyv + (size_t)(half + y) * bytesperline;
        uint16_t *dst = out + (size_t)y * (size_t)width;
        for (int x = 0; x < width; x++) dst[x] = (uint16_t)(row[2 * x] | row[2 * x + 1] << 8);
    }
}
