/* scara_crc32c.h: CRC-32C (Castagnoli, reflected polynomial 0x82F63B78).
 *
 * The check value of the ASCII string "123456789" is 0xE3069283. Used for voltage tables
 * (files and CAN uploads) so that host and drive compute exactly the same number.
 */
#ifndef SCARA_CRC32C_H
#define SCARA_CRC32C_H

#include <stddef.h>
#include <stdint.h>

/* CRC of len bytes, continuing from crc (0 to start; the pre/post inversion is internal,
 * so scara_crc32c(scara_crc32c(0, a, n), b, m) equals the CRC of a followed by b).
 * data may be NULL only when len is 0. Cost: one table look-up per byte. */
uint32_t scara_crc32c(uint32_t crc, const void *data, size_t len);

#endif /* SCARA_CRC32C_H */
